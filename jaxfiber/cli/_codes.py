"""Exit statuses of the `jaxfiber` command (the same for every subcommand)."""

EXIT_OK = 0
EXIT_FAILED_RUN = 1
"""A simulation or fit failed; the message says why, and what was computed before the failure is in the file."""
EXIT_ERROR = 2
"""Bad input: a bad scene, a missing file, an existing output without --force, a resume that does not match."""
EXIT_INTERRUPTED = 130
"""Interrupted (Ctrl-C); what was committed is in the file."""
EXIT_TERMINATED = 143
"""Terminated by SIGTERM (128 + 15), handled as Ctrl-C is: what was committed is in the file, resumable."""
