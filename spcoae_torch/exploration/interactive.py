"""A person at the terminal answers "What kind of place is this?"."""

from __future__ import annotations

from collections.abc import Callable

from spcoae_torch.envs import Environment
from spcoae_torch.errors import UserError
from spcoae_torch.observation import Observation

QUESTION = "What kind of place is this?"


class PromptTeacher:
    """Asks at each destination and turns the typed answer into words.

    Args:
        env: the environment (for the coordinates and any per-candidate picture path).
        ask: reads one line given a prompt (``input`` by default).
        say: prints a line (``print`` by default).
        tokenise: turns the answer into a list of words (whitespace split by default).
    """

    def __init__(
        self,
        env: Environment,
        ask: Callable[[str], str] = input,
        say: Callable[[str], None] = print,
        tokenise: Callable[[str], list[str]] = str.split,
    ) -> None:
        self.env, self.ask, self.say, self.tokenise = env, ask, say, tokenise

    def answer(self, a: int) -> Observation:
        x, y = self.env.candidates[a]
        place = f"candidate {a} at ({x:.2f}, {y:.2f}) m"
        pictures = [
            str(values[a])
            for name, values in self.env.extras.items()
            if "image" in name and values[a] is not None
        ]
        if pictures:
            place += f", picture: {pictures[0]}"
        self.say(f"The robot is at {place}.")
        while True:
            try:
                line = self.ask(f"{QUESTION} ")
            except EOFError:
                raise UserError(
                    "no answer on standard input: the run stops here and can be "
                    "continued with --resume"
                ) from None
            words = self.tokenise(line)
            if words:
                return Observation(position=self.env.candidates[a].copy(), words=words)
            self.say("Please answer with at least one word.")
