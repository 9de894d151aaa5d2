"""A participant's session of a user study: consent, then every condition in their order.

:func:`run_participant` walks one participant through the protocol
(:mod:`tips_gym.study.protocol`): for every (task, condition) block in the order the
counterbalancing assigned them (:mod:`tips_gym.study.counterbalance`), the instructions
screen, the practice episodes, the teaching (or tele-operation) episodes, the evaluation
and the questionnaire. Every block is an ordinary run folder under
``studies/<study>/<participant>/``; ``participant.json`` records the phase each block
has reached and is rewritten atomically after every phase, so that a session stopped at
any point (Esc, a crash, power loss) resumes where it stopped (``resume=True``): an
interrupted run continues from its last finished episode, an interrupted questionnaire
from its last answer.

A person's session is shown in one pygame window, or in any other
:class:`~tips_gym.runs.screens.Display` (``display``: a web page, with the teaching
windows drawn into it through ``window_options``).

A simulated participant (``simulated=True``) is a simulated teacher with noise
parameters drawn for that participant from the protocol's ``[simulated]`` ranges; it
goes through the same phases without screens or questionnaire. :func:`simulate` runs
many of them, in parallel processes when asked.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import time
from collections.abc import Callable, Mapping
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from datetime import datetime, timezone
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from tips_gym import presets
from tips_gym.core import atomic
from tips_gym.core.folder_lock import folder_lock
from tips_gym.feedback.teachers import NoiseModel
from tips_gym.methods import registry as methods
from tips_gym.runs.evaluation import evaluate
from tips_gym.runs.folder import CONFIG, METRICS_FILE, MetricsFile, slug
from tips_gym.runs.person import input_source, teaching_window
from tips_gym.runs.questionnaire import Questionnaire
from tips_gym.runs.screens import Display, close_display, keys_text, open_display, show
from tips_gym.runs.teaching import resume as resume_run
from tips_gym.runs.teaching import teach
from tips_gym.study import counterbalance
from tips_gym.study.protocol import Condition, Protocol, StopRule, load
from tips_gym.study.reproduce import start_pool_worker

__all__ = [
    "ASSIGNMENTS",
    "EVALUATION",
    "PARTICIPANT",
    "PHASES",
    "QUESTIONNAIRE",
    "NoImprovement",
    "Paused",
    "assign",
    "check_start",
    "participant_noise",
    "run_participant",
    "simulate",
]

#: A block's phases, in order.
PHASES = ("instructions", "practice", "teaching", "evaluation", "questionnaire", "done")
#: What a participant ID may hold: an ID, never a name.
PARTICIPANT_ID = re.compile(r"[A-Za-z0-9_-]{1,32}")
PROTOCOL, ASSIGNMENTS, PARTICIPANT, TRACE = (
    "protocol.toml",
    "assignments.json",
    "participant.json",
    "session.jsonl",
)
EVALUATION, QUESTIONNAIRE, PRACTICE = "evaluation.json", "questionnaire.json", "practice"
#: Seconds a participant's assignment waits for another process assigning at once.
ASSIGN_WAIT = 30.0
#: Seed offsets: practice runs, and the evaluation episodes (as in the study's runs).
PRACTICE_SEED, EVALUATION_SEED = 500_000, 10_000

#: What a participant reads before each method, above the condition's own text.
INSTRUCTIONS = {
    "tips": "Say how the state should change: each key pair moves one quantity down or "
    "up. The system picks the action that does what you ask, and learns to act alone.",
    "dcoach": "Say how the action should change: each key pair makes one part of the "
    "action smaller or larger. The system learns to act alone from your corrections.",
    "teleop-action": "You drive: the keys set the action directly. Nothing is learnt; "
    "how well you do is the result.",
    "teleop-state": "You steer the state: each key pair asks one quantity to go down or "
    "up, and the system picks the action. Nothing is learnt.",
}


class Paused(Exception):
    """The participant stopped the session (Esc or closed window); everything is kept."""


def study_folder(protocol: Protocol, root: str | os.PathLike[str]) -> Path:
    """``<root>/<study name>``."""
    return Path(root) / protocol.name


def check_participant(participant: str) -> str:
    """``participant`` if it is a valid ID (letters, digits, ``-``, ``_``; 1-32)."""
    if not isinstance(participant, str) or not PARTICIPANT_ID.fullmatch(participant):
        raise ValueError(
            "a participant ID is 1-32 letters, digits, '-' or '_' (an ID such as P07, never "
            f"a name), got {participant!r}"
        )
    return participant


def assign(protocol: Protocol, root: str | os.PathLike[str], participant: str) -> dict[str, Any]:
    """The participant's index and order of conditions, assigned at first sight.

    The first participant also copies the protocol into the study folder; later ones
    must bring the same protocol (a study is one protocol).

    Raises:
        ValueError: A bad ID, or a protocol other than the study's.

    """
    check_participant(participant)
    folder = study_folder(protocol, root)
    with folder_lock(folder, operation="assign", wait=ASSIGN_WAIT):
        _check_protocol(protocol, folder)
        path = folder / ASSIGNMENTS
        data = _read(path, "participants") if path.exists() else {"participants": {}}
        known = data["participants"]
        if participant not in known:
            index = len(known)
            names = [c.name for c in protocol.conditions]
            order = counterbalance.order(protocol.order.scheme, names, protocol.order.seed, index)
            known[participant] = {"index": index, "order": order}
            atomic.write_json(path, data)
        return dict(known[participant])


def _read(path: Path, key: str) -> dict[str, Any]:
    """A study file's JSON object, which must hold ``key``; a clear error otherwise."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(
            f"{path} cannot be read as JSON ({exc}); restore it from a backup"
        ) from exc
    if not isinstance(data, dict) or key not in data:
        raise ValueError(f"{path} is not a tips_gym study file: it has no {key!r}")
    return data


def _check_protocol(protocol: Protocol, folder: Path) -> None:
    path = folder / PROTOCOL
    if not path.exists():
        atomic.write_text(path, protocol.text)
    else:
        _same_protocol(protocol, folder)


def _same_protocol(protocol: Protocol, folder: Path) -> None:
    """Refuse a protocol other than the one the study in ``folder`` was started with."""
    path = folder / PROTOCOL
    if path.exists() and path.read_text() != protocol.text:
        raise ValueError(
            f"{folder} was started with another protocol ({path}); a study keeps one "
            "protocol: give that one, or a new study name for the changed protocol"
        )


def check_start(
    protocol: Protocol,
    root: str | os.PathLike[str],
    participant: str,
    *,
    resume: bool,
    simulated: bool,
) -> None:
    """Refuse, before anything is written, a session that cannot start or resume.

    The same checks as the session makes under its lock (a bad ID, another protocol,
    a session started and not resumed or resumed and never started, a simulated
    participant resumed as a person), made first so that a refused command leaves the
    study folder as it was: no assignment, no protocol copy.

    Raises:
        ValueError: Naming the participant and what to do.

    """
    check_participant(participant)
    folder = study_folder(protocol, root)
    _same_protocol(protocol, folder)
    _check_state(folder / participant, participant, resume=resume, simulated=simulated)


def _check_state(folder: Path, participant: str, *, resume: bool, simulated: bool) -> None:
    path = folder / PARTICIPANT
    if path.exists():
        state = _read(path, "blocks")
        if not resume:
            raise ValueError(
                f"{participant} already has a session in {folder}; continue it with --resume"
            )
        if bool(state.get("simulated")) != simulated:
            kind = "simulated" if state.get("simulated") else "a person"
            raise ValueError(f"{participant} in {folder} is {kind}; resume it as such")
    elif resume:
        raise ValueError(f"{participant} has no session in {folder} to resume; start it")


def participant_noise(protocol: Protocol, index: int) -> NoiseModel:
    """A simulated participant's noise: each ``[low, high]`` drawn for this index."""
    rng = np.random.default_rng([protocol.seed, index, 7907])
    fields: dict[str, Any] = {}
    for key, spec in sorted(protocol.simulated.noise.items()):
        if not isinstance(spec, list):
            fields[key] = spec
        elif key == "delay":
            fields[key] = int(rng.integers(spec[0], spec[1] + 1))
        else:
            fields[key] = float(rng.uniform(spec[0], spec[1]))
    return NoiseModel(**fields)


def _blocks(protocol: Protocol, order: list[str]) -> list[dict[str, Any]]:
    one = len(protocol.tasks) == 1
    return [
        {
            "task": task,
            "condition": name,
            "method": protocol.condition(name).method,
            "position": position,
            "path": name if one else f"{slug(task)}/{name}",
            "phase": "instructions",
        }
        for task in protocol.tasks
        for position, name in enumerate(order)
    ]


class NoImprovement:
    """A teaching callback: stop when the normalised return stops improving.

    ``rows`` are the run's episodes so far (a resumed run), so the rule continues
    where it was.
    """

    def __init__(self, rule: StopRule, rows: list[dict[str, Any]] | None = None) -> None:
        self.rule = rule
        self.best, self.since, self.episodes = -np.inf, 0, 0
        self.stopped = False
        for row in rows or ():
            self._see(float(row["normalised_return"]))

    def _see(self, value: float) -> None:
        self.episodes += 1
        if value > self.best + self.rule.min_delta:
            self.best, self.since = value, 0
        else:
            self.since += 1
        self.stopped = self.since >= self.rule.patience

    def on_episode(self, wrapper: Any, row: dict[str, Any]) -> bool:
        """Count the episode; ``False`` (stop) after ``patience`` without a new best."""
        self._see(float(row["normalised_return"]))
        return not self.stopped


@dataclass
class _Session:
    """One participant's session: the protocol, their folder and state, how they answer."""

    protocol: Protocol
    folder: Path
    state: dict[str, Any]
    person: bool
    quiet: bool
    echo: Callable[[str], None]
    size: tuple[int, int] = (960, 560)
    block: str | None = None  # the block being run, named in every trace entry
    display: Display | None = None  # None: pygame's window
    window: dict[str, Any] = field(default_factory=dict)  # the teaching windows' options

    def save(self) -> None:
        atomic.write_json(self.folder / PARTICIPANT, self.state)

    def trace(self, entry: dict[str, Any]) -> None:
        entry = {"t": time.time(), "block": self.block, **entry}
        atomic.append_text(self.folder / TRACE, json.dumps(entry) + "\n")

    def screen(self, name: str, title: str, body: str, keys: dict[str, str]) -> str:
        """A text screen; Esc pauses the session."""
        answer = show(
            title,
            body,
            keys,
            size=self.size,
            trace=self.trace,
            name=name,
            caption=f"tips_gym: {self.protocol.name}",
            display=self.display,
        )
        if answer is None:
            raise Paused(name)
        return answer

    @property
    def seed(self) -> int:
        return int(self.protocol.seed + self.state["index"])


def run_participant(
    protocol: str | os.PathLike[str] | Protocol,
    participant: str,
    *,
    root: str | os.PathLike[str] = "studies",
    resume: bool = False,
    simulated: bool = False,
    quiet: bool = False,
    echo: Callable[[str], None] | None = None,
    display: Display | None = None,
    window_options: Mapping[str, Any] | None = None,
) -> Path:
    """Walk ``participant`` through the protocol (see the module's docstring).

    Args:
        protocol: The protocol file, or a loaded protocol.
        participant: The participant's ID (``P07``; never a name).
        root: The folder of studies; the session writes ``<root>/<study>/<participant>``.
        resume: Continue a stopped session (required when the participant has one).
        simulated: A simulated participant instead of a person in the window.
        quiet: No progress bars.
        echo: Where progress lines go (default ``print``).
        display: Where the screens and the questionnaire are shown (default: one pygame
            window for the whole session).
        window_options: Passed to every teaching window
            (:func:`~tips_gym.runs.person.teaching_window`), e.g. a web display's
            :meth:`~tips_gym.runs.web.display.WebDisplay.window_options`.

    Returns:
        The participant's folder.

    Raises:
        Paused: The participant pressed Esc; ``resume=True`` continues.
        ValueError: A bad ID, another protocol, a session started and not resumed (or
            resumed and never started), a simulated participant resumed as a person.

    """
    if simulated and (display is not None or window_options):
        raise ValueError("a simulated participant has no screens: drop display and window_options")
    protocol = protocol if isinstance(protocol, Protocol) else load(protocol)
    check_start(protocol, root, participant, resume=resume, simulated=simulated)
    record = assign(protocol, root, participant)
    folder = study_folder(protocol, root) / participant
    with folder_lock(folder, operation="study"):
        state = _state(protocol, folder, participant, record, resume=resume, simulated=simulated)
        session = _Session(protocol, folder, state, not simulated, quiet, echo or print,
                           display=display, window=dict(window_options or {}))  # fmt: skip
        session.save()
        window = session.person and display is None
        if window:  # one window for the whole session
            open_display(session.size, f"tips_gym: {protocol.name}", session.trace)
        elif display is not None:
            display.record(session.trace)  # its page's connection, in the session's trace
        try:
            _walk(session)
        finally:
            if window:
                close_display()
            elif display is not None:
                display.record(None)
    return folder


def _walk(session: _Session) -> None:
    """Consent, every block, thanks."""
    if session.person and session.protocol.consent and session.state.get("consent") is None:
        _consent(session)
    for block in session.state["blocks"]:
        _run_block(session, block)
    session.block = None
    if session.person:
        session.screen("end", "Thank you", "The session is complete.", {"return": "close"})


def _state(
    protocol: Protocol,
    folder: Path,
    participant: str,
    record: dict[str, Any],
    *,
    resume: bool,
    simulated: bool,
) -> dict[str, Any]:
    path = folder / PARTICIPANT
    _check_state(folder, participant, resume=resume, simulated=simulated)
    if path.exists():
        return _read(path, "blocks")
    noise = participant_noise(protocol, record["index"]) if simulated else None
    return {
        "participant": participant,
        "study": protocol.name,
        "index": record["index"],
        "order": record["order"],
        "simulated": simulated,
        "noise": None if noise is None else dataclasses.asdict(noise),
        "teacher_model": protocol.simulated.teacher_model if simulated else None,
        "consent": None,
        "started": _now(),
        "blocks": _blocks(protocol, record["order"]),
    }


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _consent(session: _Session) -> None:
    keys = {"y": "I agree", "n": "I do not agree"}
    if session.screen("consent", "Consent", session.protocol.consent, keys) == "n":
        session.state["consent"] = None
        session.state["declined"] = _now()
        session.save()
        raise Paused("consent declined")
    session.state["consent"] = _now()
    session.save()


def _run_block(session: _Session, block: dict[str, Any]) -> None:
    steps = {
        "instructions": _instructions,
        "practice": _practice,
        "teaching": _teaching,
        "evaluation": _evaluation,
        "questionnaire": _questionnaire,
    }
    session.block = block["path"]
    while block["phase"] != "done":
        session.trace({"event": "phase", "phase": block["phase"]})
        block["phase"] = steps[block["phase"]](session, block)
        session.save()


def _instructions(session: _Session, block: dict[str, Any]) -> str:
    condition = session.protocol.condition(block["condition"])
    if session.person:
        source = input_source(block["task"], condition.method, session.protocol.device)
        body = "\n".join(
            [
                INSTRUCTIONS[condition.method],
                condition.instructions,
                "",
                "Keys:",
                keys_text(source.legend()),
                "Space ends an episode, P pauses, Esc stops (everything is kept).",
            ]
        )
        title = f"{block['position'] + 1}. {condition.name} on {block['task']}"
        session.screen("instructions", title, body, {"return": "start"})
    return "practice" if condition.practice_episodes else "teaching"


def _practice(session: _Session, block: dict[str, Any]) -> str:
    condition = session.protocol.condition(block["condition"])
    path = session.folder / PRACTICE / block["path"]
    _run(session, block, condition, path, condition.practice_episodes, PRACTICE_SEED, None)
    return "teaching"


def _teaching(session: _Session, block: dict[str, Any]) -> str:
    condition = session.protocol.condition(block["condition"])
    path = session.folder / block["path"]
    rows = MetricsFile.read(path / METRICS_FILE) if _episodes(path) else []
    stop = None if condition.stop is None else NoImprovement(condition.stop, rows)
    if stop is None or not stop.stopped:
        _run(session, block, condition, path, condition.most_episodes, 0, stop)
    block["teaching_episodes"] = _episodes(path)
    block["stopped_by"] = "no-improvement" if stop is not None and stop.stopped else "episodes"
    return "evaluation"


def _run(
    session: _Session,
    block: dict[str, Any],
    condition: Condition,
    path: Path,
    episodes: int,
    offset: int,
    stop: NoImprovement | None,
) -> None:
    """Teach (or resume) the block's run in ``path``; Esc pauses the session."""
    if _episodes(path) >= episodes:
        return  # finished before the session stopped
    source = window = None
    if session.person:
        source = input_source(block["task"], condition.method, session.protocol.device)
        window = teaching_window(
            source,
            block["task"],
            fps=condition.fps,
            countdown=session.protocol.countdown,
            size=session.size,
            title=f"tips_gym: {condition.name} on {block['task']}",
            **session.window,
        )
    common: dict[str, Any] = {
        "feedback": source,
        "window": window,
        "quiet": session.quiet,
        "echo": session.echo,
        "callbacks": [stop] if stop else None,
    }
    if (path / CONFIG).exists():
        resume_run(path, **common)
    else:
        teach(
            block["task"],
            teacher=_noise(session),
            teacher_model=_model(session, condition),
            episodes=episodes,
            seed=session.seed + offset,
            out=path,
            method=condition.method,
            overrides=condition.overrides or None,
            **common,
        )
    done = _episodes(path)
    quit = window is not None and window.quit
    if quit or (done < episodes and not (stop is not None and stop.stopped)):
        raise Paused(f"{block['path']} after {done} of {episodes} episodes")


def _episodes(path: Path) -> int:
    """The finished episodes of the run in ``path`` (0 when it has none yet)."""
    return len(MetricsFile.read(path / METRICS_FILE)) if (path / METRICS_FILE).exists() else 0


def _noise(session: _Session) -> str | NoiseModel:
    noise = session.state.get("noise")
    return "non_expert" if noise is None else NoiseModel(**noise)


def _model(session: _Session, condition: Condition) -> str:
    model = session.state.get("teacher_model") or "oracle"
    return model if condition.method in presets.FAIR_METHODS else "oracle"


def _evaluation(session: _Session, block: dict[str, Any]) -> str:
    condition = session.protocol.condition(block["condition"])
    path = session.folder / block["path"]
    result = evaluation(
        path,
        block["task"],
        condition.method,
        session.protocol.evaluation_episodes,
        EVALUATION_SEED + session.seed,
    )
    atomic.write_json(path / EVALUATION, result)
    if session.person and result["episodes"]:
        what = "your policy alone" if result["source"] == "policy" else "your last episodes"
        body = (
            f"Normalised return of {what} over {result['episodes']} episodes: "
            f"{result['normalised_return']:.2f} (0 is the task's worst, 1 its best)."
        )
        session.screen("result", "Result", body, {"return": "continue"})
    asks = session.person and session.protocol.questionnaire.asks
    return "questionnaire" if asks else "done"


def evaluation(path: Path, env_id: str, method: str, episodes: int, seed: int) -> dict[str, Any]:
    """What a block produced: its policy alone, or (tele-operation) its last episodes."""
    preset = presets.get(env_id)
    out: dict[str, Any] = {"episodes": 0, "returns": [], "normalised_returns": []}
    if episodes == 0:
        return {**out, "source": None, "return_mean": None, "normalised_return": None}
    if methods.get(method).learns_policy:
        result = evaluate(path, episodes=episodes, seed=seed)
        returns, source = [float(r) for r in result["returns"]], "policy"
        if "success_rate" in result:
            out["success_rate"] = float(result["success_rate"])
    else:
        rows = MetricsFile.read(path / METRICS_FILE)[-episodes:]
        returns, source = [float(row["return"]) for row in rows], "teleoperation"
    normalised = [float(preset.normalise(r)) for r in returns]
    return {
        **out,
        "episodes": len(returns),
        "returns": returns,
        "return_mean": float(np.mean(returns)),
        "normalised_returns": normalised,
        "normalised_return": float(np.mean(normalised)),
        "source": source,
    }


def _questionnaire(session: _Session, block: dict[str, Any]) -> str:
    spec = session.protocol.questionnaire
    seed = 1000 * int(session.state["index"]) + int(block["position"])
    asking = Questionnaire(
        spec.likert,
        tlx=spec.tlx,
        weighting=spec.weighting,
        seed=seed,
        size=session.size,
        trace=session.trace,
        title=f"tips_gym: {session.protocol.name}",
        display=session.display,
    )
    answers = asking.ask(session.folder / block["path"] / QUESTIONNAIRE)
    if answers is None:
        raise Paused(f"{block['path']} questionnaire")
    return "done"


def simulate(
    protocol: str | os.PathLike[str],
    participants: int,
    *,
    root: str | os.PathLike[str] = "studies",
    resume: bool = False,
    workers: int = 1,
    prefix: str = "S",
    quiet: bool = True,
    echo: Callable[[str], None] | None = None,
) -> list[Path]:
    """Run ``participants`` simulated participants (``S01``, ``S02``, ...).

    With ``resume=True``, finished participants are skipped and stopped ones continue.
    ``workers > 1`` runs participants in that many processes.
    """
    loaded = load(protocol)
    for name, value in (("participants", participants), ("workers", workers)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an int >= 1, got {value!r}")
    ids = [f"{prefix}{i + 1:02d}" for i in range(participants)]
    folder = study_folder(loaded, root)
    for participant in ids:  # every participant checked before any is assigned
        again = resume and (folder / participant / PARTICIPANT).exists()
        check_start(loaded, root, participant, resume=again, simulated=True)
    for participant in ids:
        assign(loaded, root, participant)  # indices follow the IDs' order
    say = echo or print
    jobs = [(os.fspath(protocol), p, os.fspath(root), resume, quiet) for p in ids]
    if workers <= 1:
        folders = []
        for job in jobs:
            folders.append(_simulated_one(*job))
            say(f"finished {folders[-1]}")
        return folders
    with ProcessPoolExecutor(
        workers,
        mp_context=get_context("spawn"),
        initializer=start_pool_worker,
        initargs=(os.getpid(),),
    ) as pool:
        folders = []
        for folder in pool.map(_simulated_one, *zip(*jobs, strict=True)):
            say(f"finished {folder}")
            folders.append(folder)
    return folders


def _simulated_one(protocol: str, participant: str, root: str, again: bool, quiet: bool) -> Path:
    folder = Path(root) / load(protocol).name / participant
    state = folder / PARTICIPANT
    if state.exists() and not again:
        raise ValueError(f"{participant} already has a session in {folder}; use --resume")
    return run_participant(
        protocol,
        participant,
        root=root,
        resume=state.exists(),
        simulated=True,
        quiet=quiet,
        echo=lambda line: None,
    )
