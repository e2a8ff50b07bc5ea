"""``python -m fbl_cli.cli``: the same as the ``fbl`` command."""

from fbl_cli.cli import main

main()
