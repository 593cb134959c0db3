"""The commands of the ``act2comm`` program (:mod:`act2comm.cli`), one module each with
``add_arguments(parser)`` and ``run(args)``; ``train`` and ``evaluate`` are the Hydra apps
behind ``train.py`` / ``act2comm-train`` and ``evaluate.py`` / ``act2comm-evaluate`` (their
configs are ``act2comm/conf``, ``conf/`` at the top level). :mod:`.common`: the one-line
errors of them all."""
