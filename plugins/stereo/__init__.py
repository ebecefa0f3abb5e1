"""Stereo stages of the ATRV-mini chain: correspondence, range from uncalibrated cameras, stereo from motion.

Tsalatsanis, Valavanis, Tsourveloudis (2007), §3.7-3.8 and §6; spec ``shared/spec/atrv.md``.
"""
