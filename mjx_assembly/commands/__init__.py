"""The command lines: ``train.py`` and ``eval.py`` at the repository root run ``commands.train``
and ``commands.eval``. They sit above every part, since a command may use any of them (eval.py's
``--video`` renders through ``viz``)."""
