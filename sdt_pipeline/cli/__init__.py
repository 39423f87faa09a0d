"""Command-line programs: each module parses arguments, calls the library and sets the exit code."""
