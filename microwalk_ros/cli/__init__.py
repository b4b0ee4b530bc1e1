"""The ``microwalk`` command line (``microwalk_ros.cli.main``): it parses and prints; the library does the work.

A command, not a library: nothing to import from here (``python -m microwalk_ros.cli.main``
runs it as a script, which importing it with the package would shadow).
"""

__all__: list[str] = []
