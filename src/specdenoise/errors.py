"""The project's error base: anything raised as a ``SpecdenoiseError`` is a user-facing
problem (bad file, bad config, missing dependency) whose message names what is wrong;
the CLI prints it in one line. Everything else is a bug and keeps its traceback."""


class SpecdenoiseError(Exception):
    pass
