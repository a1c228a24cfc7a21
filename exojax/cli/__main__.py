from exojax.cli import entry

entry()
