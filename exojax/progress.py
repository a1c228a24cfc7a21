"""One-line progress messages on stderr (the CLI's voice; tests and the library stay quiet on stdout)."""
import sys


def progress(msg):
    sys.stderr.write(f"exojax: {msg}\n")    # one write: lines from the cases' threads stay whole
    sys.stderr.flush()
