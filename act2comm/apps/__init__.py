"""The Hydra apps behind ``train.py`` / ``act2comm-train`` and ``evaluate.py`` /
``act2comm-evaluate``; their configs are ``act2comm/conf`` (``conf/`` at the top level)."""
