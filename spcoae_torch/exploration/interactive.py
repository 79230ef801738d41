"""A person at the terminal answers "What kind of place is this?".

The typed answer goes through the sentence pipeline of Experiment II
(:class:`~spcoae_torch.language.text.SentencePipeline`: lower case, punctuation and stop words
removed, singular nouns), so "the Hallway." and "hallway" are the same word. Besides an
answer, the person can type a command (:data:`COMMANDS`): ``skip`` (nothing is said here: an
empty bag of words, learned as such), ``quit`` (checkpoint and stop; ``--resume`` continues)
and ``help``. An empty line is asked again.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from spcoae_torch.envs import Environment
from spcoae_torch.errors import UserError
from spcoae_torch.observation import Observation

QUESTION = "What kind of place is this?"

#: What a person can type instead of an answer, and what each does.
COMMANDS = {
    "skip": "nothing is said here: the robot learns the place with no words",
    "quit": "save everything and stop; continue later with spcoae explore --resume DIR",
    "help": "show this help",
}

HELP = "\n".join(
    [
        "Answer with the name of the place, in a word or a sentence (e.g. 'kitchen' or 'this "
        "is the living room'): it is turned into words as Experiment II's sentences are (lower "
        "case, punctuation and stop words such as 'the' or 'is' removed, plural nouns made "
        "singular), so 'the Hallway.' and 'hallway' are the same word.",
        "Or type one of these commands:",
        *(f"  {name:<5} {what}" for name, what in COMMANDS.items()),
    ]
)


def _read_line(prompt: str) -> str:
    return input(prompt)


def _print(line: str) -> None:
    print(line, flush=True)


class QuitRequested(Exception):
    """The person typed ``quit``: the run checkpoints and stops; ``--resume`` continues it.

    :func:`~spcoae_torch.exploration.session.explore` fills in where it stopped before it lets
    the exception go on.

    Attributes:
        out: the run folder (``None`` until the run has saved).
        steps: the steps learned so far.
        total: the run's length.
    """

    def __init__(self, message: str = "quit at the prompt") -> None:
        super().__init__(message)
        self.out: Path | None = None
        self.steps: int | None = None
        self.total: int | None = None


class PromptTeacher:
    """Asks at each destination and turns the typed answer into words.

    Args:
        env: the environment (for the coordinates and any per-candidate picture path).
        ask: reads one line given a prompt (default: ``input``, looked up when called).
        say: prints a line (default: ``print``, looked up when called).
        tokenise: turns the answer into a list of words (default: the sentence pipeline
            :func:`~spcoae_torch.language.text.default_pipeline`, built now, so that its
            one warning when NLTK's data is missing comes before the first question).

    Attributes:
        last_answer: the text typed for the latest observation (``None`` before the first):
            the session keeps it in the observation log beside the bag of words.
        progress: ``(step, total)`` of the question about to be asked, when the session says;
            shown with the robot's position (the progress bar is off while a person answers).
        interactive: True: the session turns its progress bar off, so that the bar never
            writes into the prompt.
    """

    interactive = True

    def __init__(
        self,
        env: Environment,
        ask: Callable[[str], str] | None = None,
        say: Callable[[str], None] | None = None,
        tokenise: Callable[[str], list[str]] | None = None,
    ) -> None:
        if tokenise is None:
            from spcoae_torch.language.text import default_pipeline

            tokenise = default_pipeline()
        self.env, self.tokenise = env, tokenise
        self.ask = ask if ask is not None else _read_line
        self.say = say if say is not None else _print
        self.last_answer: str | None = None
        self.progress: tuple[int, int] | None = None

    def answer(self, a: int) -> Observation:
        """The observation at candidate ``a``: its position and the words typed there.

        Raises:
            QuitRequested: the person typed ``quit``.
            UserError: standard input ended (no answer will come).
        """
        x, y = self.env.candidates[a]
        place = f"candidate {a} at ({x:.2f}, {y:.2f}) m"
        pictures = [
            str(values[a])
            for name, values in self.env.extras.items()
            if "image" in name and values[a] is not None
        ]
        if pictures:
            place += f", picture: {pictures[0]}"
        lead = f"Step {self.progress[0]} of {self.progress[1]}: t" if self.progress else "T"
        self.say(f"{lead}he robot is at {place}.")
        while True:
            try:
                line = self.ask(f"{QUESTION} ")
            except EOFError:
                raise UserError(
                    "no answer on standard input: the run stops here and can be "
                    "continued with --resume"
                ) from None
            text = line.strip()
            command = text.lower()
            if not text:
                self.say(
                    "Nothing was typed: answer with at least one word (the name of the "
                    "place), or type help."
                )
                continue
            if command == "help":
                self.say(HELP)
                continue
            if command == "quit":
                raise QuitRequested()
            position = self.env.candidates[a].copy()
            if command == "skip":
                self.last_answer = line
                return Observation(position=position, words=[])
            words = self.tokenise(text)
            if not words:
                self.say(
                    f"{text!r} leaves no word once punctuation and stop words are removed: "
                    "answer with the name of the place, or type skip if nothing is said here."
                )
                continue
            self.last_answer = line
            return Observation(position=position, words=list(words))
