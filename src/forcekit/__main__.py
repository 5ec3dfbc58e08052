"""``python -m forcekit``: the ``forcekit`` command line."""

from forcekit.cli import main

if __name__ == "__main__":
    main()
