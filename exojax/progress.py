"""One-line progress messages on stderr (the CLI's voice; tests and the library stay quiet on stdout)."""
import sys


def progress(msg):
    print(f"exojax: {msg}", file=sys.stderr, flush=True)
