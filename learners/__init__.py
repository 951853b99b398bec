"""Learning components of pih: movement primitives, demonstrations and compliance models."""
