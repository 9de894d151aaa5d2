"""The 0.1 module paths import for one more release, warn, and give the new objects."""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import re
import sys
import types
import warnings
from pathlib import Path

import pytest

import tips_gym
from tips_gym import _deprecated
from tips_gym._deprecated import MOVED, SPLIT

#: Every module of tips_gym 0.1.0 (commit 1defbba) and its ``__all__`` there.
OLD_ALL = {
    "tips_gym": "FeedbackSpace TIPSWrapper",
    "tips_gym.actions": "ActionCodec make_codec",
    "tips_gym.baselines": "",
    "tips_gym.baselines.bc": "BCPolicy BCResult Demonstrations load_bc_policy open_dataset "
    "successful_pairs train_bc",
    "tips_gym.baselines.gail": "GAIL_SETTINGS REWARDS Discriminator GAILResult gail_reward "
    "load_discriminator load_gail_policy train_gail",
    "tips_gym.baselines.teleoperation": "TELEOP_METHODS ActionTeleopWrapper Demonstrator "
    "ReplayDemonstrator SimulatedDemonstrator StateTeleopWrapper neutral_action",
    "tips_gym.bench": "PointMassEnv format_table run_benchmark",
    "tips_gym.buffers": "DemonstrationBatch DemonstrationBuffer ExperienceBatch ExperienceBuffer",
    "tips_gym.checkpoint": "CheckpointError load_checkpoint save_checkpoint",
    "tips_gym.cli": "main",
    "tips_gym.dcoach": "DCOACHWrapper",
    "tips_gym.demonstrations": "FOLDER TrajectoryRecorder check_dataset_id export_minari "
    "find_recorder load_demonstrations read_episodes successful_episodes truncate_episodes",
    "tips_gym.ensemble": "DynamicsModel EnsembleDynamicsModel build_dynamics_model "
    "member_predictions",
    "tips_gym.env_bench": "format_table time_env time_envs",
    "tips_gym.envs": "",
    "tips_gym.envs.adapter": "RobosuiteEnv lookahead_of",
    "tips_gym.envs.characters": "CHARACTERS character_path resample",
    "tips_gym.envs.fetch_reach": "ENV_ID FetchLookahead FetchReachExpert preset space",
    "tips_gym.envs.fishing": "FishingExpert IiwaFishing IiwaFishingEnv preset",
    "tips_gym.envs.iiwa": "IiwaPlanarJointEnv joint_position_controller",
    "tips_gym.envs.laser_drawing": "IiwaLaserDrawing IiwaLaserDrawingEnv LaserDrawingExpert "
    "hausdorff path_distance preset",
    "tips_gym.envs.reach": "EEF_INDICES IiwaReach IiwaReachEnv ReachExpert preset",
    "tips_gym.envs.reacher": "TARGET ReacherFixedTargetEnv fingertip",
    "tips_gym.experiments": "",
    "tips_gym.experiments.report": "CLAIM_COLUMNS EPISODE_COLUMNS SUMMARY_COLUMNS build claims "
    "format_claims format_summary mean_se write_page",
    "tips_gym.experiments.reproduce": "BACKENDS DEFAULT_EVAL_EPISODES ENVS METHODS TEACHERS Job "
    "load_plan machine parse_list plan reproduce run_job",
    "tips_gym.experts": "CartPoleExpert CartPoleParameters LunarLanderExpert ReacherExpert",
    "tips_gym.exploration": "EXPLORATIONS DisagreementExplorer state_disagreement",
    "tips_gym.feedback": "NOISE_PRESETS ActionTeacher Control FeedbackLog FeedbackSource "
    "NoFeedback NoiseModel ReplayFeedback StateTeacher TargetTeacher check_feedback read_log",
    "tips_gym.feedback.base": "Control FeedbackSource NoFeedback check_feedback",
    "tips_gym.feedback.gamepad": "GamepadFeedback Joystick open_joystick",
    "tips_gym.feedback.keyboard": "DEFAULT_KEYS RESERVED_KEYS InteractiveSource KeyBindings "
    "KeyboardFeedback key_code",
    "tips_gym.feedback.lookahead": "Lookahead SimulatorLookahead",
    "tips_gym.feedback.replay": "FeedbackLog ReplayFeedback read_log",
    "tips_gym.feedback.teachers": "NOISE_PRESETS ActionTeacher NoiseModel StateTeacher "
    "TargetTeacher resolve_noise",
    "tips_gym.feedback.teleop": "GamepadTeleop KeyboardTeleop action_feedback action_names",
    "tips_gym.learners": "DynamicsLearner PolicyLearner",
    "tips_gym.models": "ForwardDynamicsModel Normaliser Policy mlp",
    "tips_gym.presets": "Preset get make_action_teacher make_dcoach make_demonstrator "
    "make_teacher make_teleop make_wrapper names register",
    "tips_gym.runs": "METHODS METRICS compare_metrics evaluate evaluate_policy load_run "
    "plot_learning_curve read_config replay resume teach",
    "tips_gym.selection": "SELECTORS CEMSelector GradientSelector Objective Selection "
    "UniformSelector make_selector rollout torch_coordinates unrealisable",
    "tips_gym.selection_bench": "DIMENSIONS SELECTORS format_table known_model plot run_benchmark",
    "tips_gym.selection_studies": "HeldActionLookahead cartpole_angle_study exploration_study "
    "plot_exploration reach_study teach_and_evaluate",
    "tips_gym.session": "TRACE TeachingWindow WindowStats",
    "tips_gym.spaces": "FeedbackSpace batch_of_one batch_unflatten check_observation_space",
    "tips_gym.wrapper": "TIPSWrapper",
}

KEPT = sorted(set(OLD_ALL) - set(MOVED))
MIGRATION = Path(__file__).resolve().parent.parent / "docs" / "migration.md"


def _is_real_module(name: str) -> bool:
    """Whether a file of the package (not the alias finder) provides ``name``."""
    parent, _, leaf = name.rpartition(".")
    if not parent:
        return importlib.util.find_spec(name) is not None
    package = importlib.import_module(parent) if parent not in MOVED else None
    path = getattr(package, "__path__", None)
    return path is not None and importlib.machinery.PathFinder.find_spec(name, path) is not None


def _import_fresh(name: str, monkeypatch: pytest.MonkeyPatch) -> list[warnings.WarningMessage]:
    """Import ``name`` anew (its parent already imported) and return the aliases' warnings."""
    parent, _, leaf = name.rpartition(".")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        importlib.import_module(parent)
    monkeypatch.delitem(sys.modules, name, raising=False)
    monkeypatch.delitem(vars(sys.modules[parent]), leaf, raising=False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        importlib.import_module(name)
    return [w for w in caught if " is deprecated; import from " in str(w.message)]


def _alias(name: str) -> types.ModuleType:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return importlib.import_module(name)


def test_the_table_names_every_0_1_module_that_is_gone_and_no_other() -> None:
    gone = {name for name in OLD_ALL if not _is_real_module(name)}
    assert set(MOVED) == gone
    assert set(SPLIT) <= set(MOVED)


@pytest.mark.parametrize("old", sorted(MOVED))
def test_an_old_path_imports_and_warns_once_naming_the_new_path(
    old: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    caught = _import_fresh(old, monkeypatch)
    assert [w.category for w in caught] == [DeprecationWarning]
    text = str(caught[0].message)
    assert text.startswith(f"{old} is deprecated; import from {MOVED[old]}")
    assert text.endswith("(the old path goes away in 0.3)")
    assert all(home in text for home in SPLIT.get(old, {}).values())
    with warnings.catch_warnings(record=True) as again:
        warnings.simplefilter("always")
        importlib.import_module(old)
    assert again == []


@pytest.mark.parametrize("old", sorted(MOVED))
def test_the_0_1_public_names_of_an_old_path_are_the_new_modules_objects(old: str) -> None:
    alias = _alias(old)
    for name in OLD_ALL[old].split():
        home = importlib.import_module(_deprecated.new_home(old, name))
        assert name in vars(home), f"{old}.{name} is not in {home.__name__}"
        assert getattr(alias, name) is vars(home)[name], f"{old}.{name}"
        assert name in alias.__all__
        assert name in dir(alias)


@pytest.mark.parametrize("kept", KEPT)
def test_a_kept_path_still_offers_its_0_1_public_names(kept: str) -> None:
    module = importlib.import_module(kept)
    missing = [name for name in OLD_ALL[kept].split() if not hasattr(module, name)]
    assert missing == []


def test_the_old_wrapper_path_gives_the_same_class_as_the_package() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from tips_gym.spaces import FeedbackSpace
        from tips_gym.wrapper import TIPSWrapper
    assert TIPSWrapper is tips_gym.TIPSWrapper
    assert FeedbackSpace is tips_gym.FeedbackSpace


def test_the_split_modules_give_the_objects_of_their_new_homes() -> None:
    from tips_gym.baselines import bc
    from tips_gym.cli import reproduce as reproduce_command
    from tips_gym.feedback import demonstrators
    from tips_gym.runs import export

    demonstrations = _alias("tips_gym.demonstrations")
    assert demonstrations.export_minari is tips_gym.runs.export_minari is export.export_minari
    assert demonstrations.successful_episodes is bc.successful_episodes
    teleoperation = _alias("tips_gym.baselines.teleoperation")
    for name in ("Demonstrator", "ReplayDemonstrator", "SimulatedDemonstrator", "neutral_action"):
        assert getattr(teleoperation, name) is getattr(demonstrators, name)
    reproduce = _alias("tips_gym.experiments.reproduce")
    assert reproduce.main is reproduce_command.main
    assert reproduce.add_parser is reproduce_command.add_parser


def test_the_warning_points_at_the_users_import_statement(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    _alias("tips_gym.dcoach")
    monkeypatch.delitem(sys.modules, "tips_gym.dcoach")
    monkeypatch.delitem(vars(tips_gym), "dcoach", raising=False)
    with pytest.warns(DeprecationWarning, match=r"tips_gym\.methods\.dcoach") as caught:
        import tips_gym.dcoach as dcoach  # noqa: F401
    assert [w.filename for w in caught if "tips_gym.dcoach" in str(w.message)] == [__file__]


def test_an_unknown_attribute_raises_attribute_error_naming_the_new_module() -> None:
    alias = _alias("tips_gym.wrapper")
    with pytest.raises(AttributeError, match=r"'tips_gym\.wrapper'.*'tips_gym\.core\.wrapper'"):
        _ = alias.NoSuchThing
    with pytest.raises(ImportError, match="NoSuchThing"):
        exec("from tips_gym.wrapper import NoSuchThing", {})
    assert not hasattr(alias, "__file__")  # the new module's dunders are its own


def test_a_star_import_from_an_old_path_gives_its_public_names() -> None:
    namespace: dict[str, object] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        exec("from tips_gym.dcoach import *", namespace)
    from tips_gym.methods.dcoach import DCOACHWrapper

    assert namespace["DCOACHWrapper"] is DCOACHWrapper


def test_an_old_package_path_holds_its_old_submodules() -> None:
    envs = _alias("tips_gym.envs")
    assert envs.__path__ == []
    assert not hasattr(_alias("tips_gym.wrapper"), "__path__")
    reacher = _alias("tips_gym.envs.reacher")
    assert envs.reacher is reacher
    from tips_gym.tasks.reacher import ReacherFixedTargetEnv

    assert reacher.ReacherFixedTargetEnv is ReacherFixedTargetEnv


def test_an_old_gymnasium_entry_point_still_loads() -> None:
    from gymnasium.envs.registration import load_env_creator

    from tips_gym.tasks.reacher import ReacherFixedTargetEnv

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        creator = load_env_creator("tips_gym.envs.reacher:ReacherFixedTargetEnv")
    assert creator is ReacherFixedTargetEnv


def test_the_finder_is_installed_once_after_the_real_finders() -> None:
    _deprecated.install()
    finders = [f for f in sys.meta_path if isinstance(f, _deprecated.AliasFinder)]
    assert len(finders) == 1
    assert sys.meta_path.index(finders[0]) > sys.meta_path.index(importlib.machinery.PathFinder)


def test_the_migration_page_lists_every_alias() -> None:
    rows = re.findall(r"^\| `([\w.]+)` \| `([\w.]+)` \| ([\d.]+) \|$", MIGRATION.read_text(), re.M)
    expected = dict(MOVED)
    for old, names in SPLIT.items():
        expected.update({f"{old}.{name}": f"{home}.{name}" for name, home in names.items()})
    assert {old: new for old, new, _ in rows} == expected
    assert {version for _, _, version in rows} == {_deprecated.REMOVED_IN}
