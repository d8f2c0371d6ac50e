"""One module per `pursuit` subcommand."""
