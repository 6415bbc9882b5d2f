"""``python -m thelen``: the ``thelen`` command line (see ``thelen --help``)."""

from .cli import main

if __name__ == "__main__":
    main(prog_name="thelen")
