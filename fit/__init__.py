"""BTF fitting (thesis chapter 4): normal, ambient and specular maps from photographs under many lights.

readers: btf_reader (Bonn UBO2003 zips/folders; bonn_layout: a view must hold its layout's lights), stack_reader
(lights.json), diligent_reader (the DiLiGenT layout; matfile: MATLAB level-5 arrays), loader (dispatch + checks);
mask (object and background texels); confidence (per-texel conditioning, a kernel) and confidence_map (its bound,
the confidence map);
fit (Taichi kernels sharing kernel_types and loop_steer, how their loops step): lstsq (BTFFit,
eq. 4.21-4.27), lstsq_rings (closed-form per-ring errors), lstsq_clipped (texels with clipped samples),
robust_trimmed (trimmed start + IRLS: --method robust), robust (IRLS from the LS start), lobe (robust fits: the
diffuse part refitted with the lobe modelled, eq. L.1/L.2),
specular (eq. 4.29/4.30 exponent sweep); probe (errors), pipeline (the whole fit),
report (output folder, tables, figures); synth (synthetic fabrics) and synth_objects (glossy curved objects) with
ground truth, synth_diligent (a sphere in the DiLiGenT layout), numpy_ref (numpy reference and bench baseline).
"""
