"""``python -m geocage`` runs the command-line interface."""

from geocage.cli.main import main

if __name__ == "__main__":
    main()
