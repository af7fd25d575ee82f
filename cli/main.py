"""Entry point of the `tangleidx` command."""
import click


@click.group()
def main() -> None:
    """tangleidx: index and search close-contact two-character motion capture."""


if __name__ == "__main__":
    main()
