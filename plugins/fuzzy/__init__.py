"""Fuzzy inference: a general Mamdani engine and table-style 1-D estimators."""
