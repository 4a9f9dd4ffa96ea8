"""The names of the fit methods and ambient modes (no Taichi import: the CLI's parser reads them).

  thesis        eq. 4.21-4.27 over the unclipped samples (fit.lstsq, fit.lstsq_rings, fit.lstsq_clipped)
  trimmed       rank-trimmed least squares (fit.robust_trimmed)
  trimmed-irls  the same, then IRLS with max() restored (fit.robust_trimmed); `robust` names it
  ls-irls       IRLS with max() restored from the thesis LS start (fit.robust)
"""
METHODS = ("thesis", "trimmed", "trimmed-irls", "ls-irls")
ALIASES = {"robust": "trimmed-irls"}        # the robust default, chosen by measurement (docs/fitting.md)
AMBIENT_MODES = ("auto", "fit", "zero")
