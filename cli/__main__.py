"""`python -m cli` runs the `drivelog` command."""

from cli.app import main

main()
