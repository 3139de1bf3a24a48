"""Learned re-identification: support extraction, encoder, matcher, training."""
