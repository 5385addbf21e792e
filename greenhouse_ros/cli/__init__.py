"""Command-line interface: `greenhouse-ros <subcommand>`, one module per subcommand."""
