"""The clock model (issue 34): features, numpy inference, the filter, files, named errors, the
wrapper's wiring, and one end-to-end check under a stochastic continuous policy."""

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import rhex_gym  # noqa: F401
from rhex_gym.bridge.clock_model_data import ACTION_BOX, model_metadata
from wrappers import TableError, TerrainLabelObservation
from wrappers.core.clock_model import (
    SHIPPED_CLOCK_MODEL,
    ClockLabeler,
    ClockModel,
    ClockOutsideBox,
    GroundFilter,
    clock_action,
    feature_vector,
    filter_sequence,
    load_clock_model,
    pool_bins,
)

GROUNDS = ["a", "b", "c"]


def tiny_model(seed=0, k=4, pool=2, hidden=5, grounds=GROUNDS, **meta):
    """A random MLP over the features of k bins, pooled by ``pool``."""
    rng = np.random.default_rng(seed)
    n_in = 6 * (k // pool) + 8
    weights = [(rng.normal(size=(n_in, hidden)), rng.normal(size=hidden)),
               (rng.normal(size=(hidden, len(grounds))), rng.normal(size=len(grounds)))]
    md = {"k": k, "pool": pool, "grounds": list(grounds), "action_box": ACTION_BOX,
          "action_mode": "continuous", "switch": 0.05, "beta": 0.5, "floor": 1e-3,
          "unknown_threshold": 0.4, **meta}
    return ClockModel(weights, rng.normal(size=n_in), rng.uniform(0.5, 2, n_in), md)


def fake_stride(gait=(0.6, 0.6, 0.9, 0.0), n=120, seed=0):
    rng = np.random.default_rng(seed)
    z = rng.normal(size=(n, 2))
    return {"t": np.arange(n) * 1e-3, "hip_angle": z, "ref_angle": 0 * z, "hip_speed": 2 * z,
            "ref_speed": 0 * z, "torque": 3 * z, "gait": np.array(gait)}


def test_clock_action_box_and_named_error():
    a = clock_action((0.4, 0.75, 1.05, 0.0), ACTION_BOX)
    np.testing.assert_allclose(a, [-1.0, 1.0, 0.0, 0.0], atol=1e-12)
    with pytest.raises(ClockOutsideBox, match="field 0 = 1.2"):
        clock_action((1.2, 0.6, 0.9, 0.0), ACTION_BOX)
    with pytest.raises(ClockOutsideBox, match="field 3"):
        clock_action((0.6, 0.6, 0.9, 0.5), ACTION_BOX)


def test_features_layout_and_pooling():
    b = np.arange(4 * 6, dtype=float).reshape(4, 6)
    np.testing.assert_allclose(pool_bins(b, 2), (b[0::2] + b[1::2]) / 2)
    x = feature_vector(b, np.ones(4), -np.ones(4), pool=1)
    assert x.shape == (6 * 4 + 8,)
    np.testing.assert_allclose(x[:4], b[:, 0])  # channel-major: channel 0's bins first
    np.testing.assert_allclose(x[-8:], [1] * 4 + [-1] * 4)


def test_numpy_inference_matches_torch():
    torch = pytest.importorskip("torch")
    m = tiny_model()
    x = np.random.default_rng(1).normal(size=(7, m.n_features))
    net = torch.nn.Sequential(torch.nn.Linear(m.n_features, 5), torch.nn.ReLU(),
                              torch.nn.Linear(5, 3)).double()
    with torch.no_grad():
        for lin, (w, b) in zip([net[0], net[2]], m.weights, strict=True):
            lin.weight.copy_(torch.from_numpy(w.T))
            lin.bias.copy_(torch.from_numpy(b))
        want = torch.log_softmax(net(torch.from_numpy((x - m.mean) / m.std)), 1).numpy()
    np.testing.assert_allclose(m.log_proba(x), want, atol=1e-10)


def test_fast_path_equals_the_reference_features_and_net():
    from wrappers.core.clock_model import binned_channels, pooled_channel_rows

    m = tiny_model(k=8, pool=2)
    for n, seed in ((120, 0), (97, 1), (8, 2), (5, 3)):  # n < k: upsampled as markers does
        s = fake_stride(gait=(0.55, 0.6, 1.2, -0.1), n=n, seed=seed)
        np.testing.assert_allclose(pooled_channel_rows(s, 8, 2),
                                   pool_bins(binned_channels(s, 8), 2).T, rtol=1e-12,
                                   atol=1e-12)
        prev = clock_action((0.9, 0.7, 0.7, 0.15), ACTION_BOX)
        got, clock = m.stride_log_proba(s, prev.tolist())
        x, want_clock = m.features(s, prev)
        np.testing.assert_allclose(clock, want_clock, atol=1e-12)
        np.testing.assert_allclose(got, m.log_proba(x), atol=1e-4)  # float32
    with pytest.raises(ClockOutsideBox, match="field 1"):
        m.stride_log_proba(fake_stride(gait=(0.6, 0.9, 0.9, 0.0)), None)


def test_filter_equals_the_hmm_forward_recursion():
    rng = np.random.default_rng(3)
    seq = np.log(rng.dirichlet(np.ones(4), size=12))
    switch, beta, floor = 0.05, 0.7, 1e-3
    post, want = np.full(4, 0.25), []
    for lp in seq:
        prior = (1 - switch) * post + switch * (1 - post) / 3
        w = np.log(prior) + beta * np.maximum(lp, np.log(floor))
        post = np.exp(w - w.max())
        post /= post.sum()
        want.append(post)
    np.testing.assert_allclose(filter_sequence(seq, switch, beta, floor), want, rtol=1e-12)


def test_filter_persists_and_switches():
    good = np.log(np.array([0.8, 0.1, 0.1]))
    other = np.log(np.array([0.1, 0.1, 0.8]))
    seq = np.array([good] * 10 + [other] + [good] * 5 + [other] * 6)
    post = filter_sequence(seq, switch=0.05, beta=0.7, floor=1e-3)
    top = post.argmax(1)
    assert (top[:10] == 0).all()
    assert top[10] == 0  # one stride's contrary evidence does not flip it
    assert (top[-3:] == 2).all()  # a lasting change does, within a few strides
    np.testing.assert_allclose(post.sum(1), 1.0)
    with pytest.raises(ValueError, match="switch"):
        GroundFilter(3, switch=1.5)


def test_labeler_answers_every_stride_and_restricts_grounds():
    m = tiny_model()
    lab = ClockLabeler(m)
    out = [lab.update(fake_stride(seed=s)) for s in range(5)]
    assert all(o.name in GROUNDS + ["unknown"] for o in out)
    sub = ClockLabeler(m, ["c", "a"])
    assert sub.names == ["a", "c"]
    assert all(sub.update(fake_stride(seed=s)).name in ("a", "c", "unknown") for s in range(5))
    with pytest.raises(ClockOutsideBox):
        lab.update(fake_stride(gait=(0.2, 0.6, 0.9, 0.0)))


def test_combined_label_table_wins_and_its_unknown_holds_on_the_same_clock():
    from wrappers.core.classifier import UNKNOWN, StrideLabel
    from wrappers.core.clock_model import CombinedLabel

    m = tiny_model(unknown_threshold=0.0)  # the clock model always answers
    comb = CombinedLabel(m, {"a": 0, "b": 1, "c": 2}, unknown=True)

    def lab(steady, stride_label, held):
        return StrideLabel(steady, 0.0, 0.01, stride_label, held, 0.5, math.nan, 0.0)

    s = fake_stride()
    shown, source, cl = comb.update(lab(False, -1, -1), s)  # today's path silent
    assert source == "clock_model" and shown.held_label == comb.ids[cl.name]
    shown, source, _ = comb.update(lab(True, 1, 1), s)  # a steady stride the table matched
    assert source == "table" and shown.held_label == 1
    shown, source, _ = comb.update(lab(True, UNKNOWN, UNKNOWN), s)  # outside the table
    assert source == "table" and shown.held_label == UNKNOWN
    shown, source, _ = comb.update(lab(False, -1, UNKNOWN), s)  # same clock, unsteady
    assert source == "held" and shown.held_label == UNKNOWN
    other = fake_stride(gait=(0.7, 0.6, 0.9, 0.0))  # a new clock: the clock model again
    shown, source, cl = comb.update(lab(False, -1, UNKNOWN), other)
    assert source == "clock_model" and shown.held_label == comb.ids[cl.name]


def test_save_load_round_trip_and_bad_files(tmp_path):
    m = tiny_model(robot={"body_mass": 2.5})
    path = tmp_path / "m.npz"
    m.save(path)
    back = load_clock_model(path, {"action_mode": "continuous"})
    x = np.random.default_rng(2).normal(size=(3, m.n_features))
    np.testing.assert_allclose(back.log_proba(x), m.log_proba(x), atol=1e-4)  # float32 file
    assert back.grounds == GROUNDS and back.metadata["format_version"] == 1
    with pytest.raises(TableError, match="another robot: body_mass"):
        load_clock_model(path, {"robot": {"body_mass": 3.0}})
    with pytest.raises(TableError, match="another action_mode"):
        load_clock_model(path, {"action_mode": "discrete"})
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(TableError, match="not an .npz"):
        load_clock_model(bad)
    other = tmp_path / "other.npz"
    np.savez(other, metadata=np.array(json.dumps({"kind": "marker_table"})))
    with pytest.raises(TableError, match="kind"):
        load_clock_model(other)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["w1"] = arrays["w1"][:, :2]  # two outputs for three grounds
    broken = tmp_path / "broken.npz"
    np.savez(broken, **arrays)
    with pytest.raises(TableError, match="do not fit together"):
        load_clock_model(broken)
    with pytest.raises(FileNotFoundError):
        load_clock_model(tmp_path / "absent.npz")


def test_train_net_learns_a_separable_problem():
    pytest.importorskip("torch")
    from wrappers.core.clock_model_train import train_net

    rng = np.random.default_rng(0)
    y = rng.integers(0, 3, 600)
    x = rng.normal(size=(600, 10)) + 5.0 * np.eye(3, 10)[y]
    weights, mean, std, hist = train_net(x, y, 3, hidden=(16,), epochs=15, batch=64,
                                         x_val=x, y_val=y, log=None)
    n_in = 6 * 0 + 10
    m = ClockModel.__new__(ClockModel)  # the weights alone (features of another size)
    m.weights, m.mean, m.std = weights, mean, std
    assert weights[0][0].shape == (n_in, 16)
    assert (ClockModel.log_proba(m, x).argmax(1) == y).mean() > 0.9
    assert hist["val_accuracy"][-1] > 0.9


def test_metadata_records_versions():
    meta = model_metadata(["k30000", "sand"])
    assert meta["action_mode"] == "continuous" and meta["env_id"] == "BipedRHex-v2"
    assert meta["numpy_version"] == np.__version__ and "torch_version" in meta
    assert meta["ground_properties"]["sand"]["bearing"] > 0


needs_model = pytest.mark.skipif(not SHIPPED_CLOCK_MODEL.exists(), reason="no shipped model")


@needs_model
def test_wrapper_defaults_by_action_mode():
    cont = TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2", action_mode="continuous"))
    assert cont.clock_label is not None
    disc = TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2"))
    assert disc.clock_label is None
    off = TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2", action_mode="continuous"),
                                  clock_model=False)
    assert off.clock_label is None
    with pytest.raises(TableError, match="action_mode"):
        TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2"), clock_model=True)
    with pytest.raises(ValueError, match="clock_model"):
        TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2"), clock_model=3)


@needs_model
def test_shipped_model_fits_the_env_and_is_small():
    m = load_clock_model(SHIPPED_CLOCK_MODEL)
    assert SHIPPED_CLOCK_MODEL.stat().st_size < 2_000_000
    assert m.grounds == list(rhex_gym.world.grounds.GROUNDS)
    assert 0 < m.metadata["switch"] < 1 and math.isfinite(m.metadata["unknown_threshold"])


@needs_model
def test_end_to_end_stochastic_policy_gets_labels():
    """A Gaussian policy on the mixed track: the label is there on every stride and mostly
    right (loose: a silent or random label fails)."""
    env = TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2", action_mode="continuous",
                                           track="mixed"))
    rng = np.random.default_rng(5)
    mean = rng.uniform(-0.6, 0.6, 4)
    env.reset(seed=123)
    right, n, last, count = 0, 0, None, 0
    for _ in range(80):
        a = np.clip(mean + 0.1 * rng.standard_normal(4), -1, 1).astype(np.float32)
        obs, _, term, trunc, info = env.step(a)
        assert info["terrain_label"]["name"] != ""
        assert obs[-14:-6].sum() == 1.0  # the one-hot shows it
        g = info["ground"]
        count = count + 1 if g == last else 1
        last = g
        if count >= 3:
            n += 1
            right += info["terrain_label"]["name"] == g
        if term or trunc:
            break
    assert n > 30 and right / n > 0.95


@needs_model
@pytest.mark.parametrize("sensor", [None, "default"])
def test_shipped_model_names_every_ground_under_a_stochastic_policy(sensor):
    """A few simulated strides per ground (uniform tracks, a Gaussian policy, sigma 0.1): the
    shipped model names each ground from its 3rd stride on. A broken model (weights, class
    order, feature scaling, filter settings) fails this."""
    from rhex_gym.world.grounds import GROUNDS, ground_segment
    from rhex_gym.world.track import Track

    wrong = {}
    for j, g in enumerate(GROUNDS):
        env = TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2",
                                               action_mode="continuous", sensor=sensor,
                                               track=Track([ground_segment(g, 50.0)])))
        rng = np.random.default_rng(40 + j)
        mean = rng.uniform(-0.6, 0.6, 4)
        env.reset(seed=900 + j)
        names = []
        for _ in range(8):
            a = np.clip(mean + 0.1 * rng.standard_normal(4), -1, 1).astype(np.float32)
            *_, info = env.step(a)
            assert info["terrain_label"]["source"] == "clock_model"
            names.append(info["terrain_label"]["name"])
        wrong[g] = sum(n != g for n in names[2:])
    assert sum(wrong.values()) <= 2, wrong


@needs_model
def test_vector_wrapper_gives_each_sub_env_the_single_wrappers_label():
    from wrappers.gym.vector_observation import VectorTerrainLabelObservation

    n, kw = 2, {"action_mode": "continuous", "track": "mixed"}
    venv = VectorTerrainLabelObservation(gym.make_vec("rhex_gym:BipedRHex-v2", num_envs=n,
                                                      vectorization_mode="vector_entry_point",
                                                      **kw))
    assert venv.clock_labels is not None
    singles = [TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2", **kw))
               for _ in range(n)]
    venv.reset(seed=3)
    for i, e in enumerate(singles):
        e.reset(seed=3 + i)
    rng = np.random.default_rng(0)
    means = rng.uniform(-0.6, 0.6, (n, 4))
    for _ in range(12):
        act = np.clip(means + 0.1 * rng.standard_normal((n, 4)), -1, 1).astype(np.float32)
        vobs, *_, vinfo = venv.step(act)
        for i, e in enumerate(singles):
            o, *_, info = e.step(act[i])
            np.testing.assert_allclose(vobs[i], o, rtol=1e-5, atol=1e-5)
            assert vinfo["terrain_label"]["source"][i] == info["terrain_label"]["source"]
    assert set(vinfo["terrain_label"]["source"]) <= {"clock_model", "held"}


def test_robot_range_check_names_the_field():
    from wrappers.core.clock_model import check_robot_fits

    meta = model_metadata(["k30000"])
    nominal = dict(meta["robot"])
    check_robot_fits(meta, nominal)  # the nominal robot
    check_robot_fits(meta, dict(nominal, body_mass=2.5 * 1.15))  # inside the trained range
    check_robot_fits(meta, nominal, {"body_mass": (0.8, 1.2), "stall_torque": (0.9, 1.1)})
    with pytest.raises(TableError, match="body_mass"):
        check_robot_fits(meta, dict(nominal, body_mass=4.0))
    with pytest.raises(TableError, match="hip_kp"):  # not varied in training: must be nominal
        check_robot_fits(meta, dict(nominal, hip_kp=25.0))
    with pytest.raises(TableError, match="leg_stiffness"):
        check_robot_fits(meta, nominal, {"leg_stiffness": (0.5, 1.0)})


@needs_model
def test_wrapper_refuses_a_robot_outside_the_trained_range():
    from rhex_gym.world.params import RobotParams
    from wrappers import MarkerTable
    from wrappers.core.table import DEFAULT_TABLE

    table = MarkerTable.load(DEFAULT_TABLE)  # an object: used as it is (a calibrated table)
    heavy = {"action_mode": "continuous", "robot": RobotParams(body_mass=4.0)}
    with pytest.warns(RuntimeWarning, match="body_mass"):
        env = TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2", **heavy), table=table)
    assert env.clock_label is None  # default: no clock model, with a warning
    with pytest.raises(TableError, match="body_mass"):
        TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2", **heavy), table=table,
                                clock_model=True)
    inside = TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2", action_mode="continuous",
                                              robot=RobotParams(body_mass=2.8)), table=table)
    assert inside.clock_label is not None
    varied = TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2", action_mode="continuous",
                                              robot_variation="default"))
    assert varied.clock_label is not None and not varied.clock_label.table_first


def test_label_vector_is_label_rows_row_bit_for_bit():
    from wrappers.core.classifier import UNKNOWN, StrideLabel
    from wrappers.gym.observation import LabelClock, label_rows, label_space, label_vector

    ids = [0, 1, 2, UNKNOWN]
    for age in (True, False):
        space = label_space(len(ids), age)
        for held, d, margin, est in ((1, 0.02, 0.3, 8000.0), (-1, math.inf, math.nan, math.nan),
                                     (UNKNOWN, 0.0, 2.0, -1.0), (7, 1e-30, 0.5, 1e12)):
            lab = StrideLabel(True, d, 0.01, held, held, margin, est, 0.0)
            clock = LabelClock()
            clock.update(lab)
            np.testing.assert_array_equal(label_vector(lab, ids, space, clock),
                                          label_rows([lab], ids, space, [clock])[0])
