# yaml-language-server: $schema=../../schemas/pipeline.schema.json
# The ATRV-mini paper's fixed colour bounds (Tsalatsanis et al. 2007, Eq. 3, 19-20, 22; spec atrv.md),
# tuned to its cameras and lights: retune them here (or with --set threshold.params.KEY=VALUE) for
# yours. A fragment, not a pipeline: atrv_base.yaml includes it, so every ATRV pipeline (and the
# studies) gets these values for its `threshold` node. The adaptive thresholds (Eq. 1-2's T, Eq. 3's
# T1-T4, the CMY peaks) come from each image's histograms; only these bounds are fixed.
# `navflow describe colour.threshold` says what each one is.
nodes:
  threshold:
    params:
      # YCbCr, Eq. 3 (red: Cr > T1 and these Cb bounds; green: both ranges; blue and yellow: adaptive only)
      ycbcr_red_cb_min: 130
      ycbcr_red_cb_max: 160
      ycbcr_green_cb_min: 70
      ycbcr_green_cb_max: 100
      ycbcr_green_cr_min: 85
      ycbcr_green_cr_max: 120
      # HSI, Eq. 19-20 (hue in degrees, saturation in [0, 1]); red's hue wraps through 0 (min > max)
      hsi_yellow_h_min_deg: 55.0
      hsi_yellow_h_max_deg: 65.0
      hsi_yellow_s_min: 0.35      # strict: S > 0.35 (Eq. 19)
      hsi_yellow_s_max: 0.43      # strict: S < 0.43
      hsi_red_h_min_deg: 355.0    # interpretation of the garbled "35..5": H >= 355 or H <= 5
      hsi_red_h_max_deg: 5.0
      hsi_red_s_min: 0.70
      hsi_red_s_max: 0.80
      hsi_green_h_min_deg: 115.0
      hsi_green_h_max_deg: 125.0
      hsi_green_s_min: 0.35
      hsi_green_s_max: 0.54
      hsi_blue_h_min_deg: 235.0
      hsi_blue_h_max_deg: 245.0
      hsi_blue_s_min: 0.66
      hsi_blue_s_max: 0.94
      # CMY, Eq. 21-22 (C = 255 - R, M = 255 - G, Y = 255 - B; yellow: Y > T1 and C below this)
      cmyk_yellow_c_max: 5
      cmyk_red_c_min: 80
      cmyk_red_c_max: 115
      cmyk_green_m_min: 80        # the equation's 80 (the prose says 8)
      cmyk_green_m_max: 135
      cmyk_blue_m_min: 180
      cmyk_blue_m_max: 230
