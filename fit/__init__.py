"""BTF fitting (thesis chapter 4): normal, ambient and specular maps from photographs under many lights.

readers: btf_reader (Bonn UBO2003 zips/folders), stack_reader (lights.json), loader (dispatch + checks);
fit: lstsq (eq. 4.21-4.27 and the robust IRLS, Taichi), specular (eq. 4.29/4.30 exponent sweep), probe (errors),
pipeline (the whole fit), report (output folder, tables, figures); synth (synthetic materials with ground truth),
bundled (cached demo materials), numpy_ref (numpy baseline for the bench).
"""
