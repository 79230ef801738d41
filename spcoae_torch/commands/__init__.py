"""Subcommands of the ``spcoae`` console command.

Each module here defines ``register(subparsers)``, which adds one subcommand whose parser has
``func`` set (via ``set_defaults``) to a callable taking the parsed arguments and returning the
exit code. Add a module and list it in :data:`COMMAND_MODULES`.
"""

COMMAND_MODULES: list[str] = [
    "spcoae_torch.commands.show_env",
    "spcoae_torch.commands.explore",
    "spcoae_torch.commands.exp2",
    "spcoae_torch.commands.exp1",
    "spcoae_torch.commands.prelim",
]
