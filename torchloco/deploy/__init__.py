"""Deployment: the exported policy (``export``); no training code and no simulator imports here."""
