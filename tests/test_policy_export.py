import numpy as np
import pytest

from amfea_ros.core import UnifiedSpace, architecture
from amfea_ros.policy import MLPPolicy
from amfea_ros.policy.mlp import param_count

torch = pytest.importorskip("torch")
from amfea_ros.policy.torch_export import export_torchscript, to_torch  # noqa: E402


@pytest.mark.parametrize(
    "task,activation,dtype,spread",
    [("reach-v3", "tanh", np.float32, 0.05), ("door-open-v3", "relu", np.float32, 0.05),
     ("door-open-v3", "tanh", np.float64, 0.3), ("push-v3", "relu", np.float64, 0.3),
     ("push-v3", "relu_linear", np.float64, 0.5), ("reach-v3", "relu_linear", np.float32, 0.5)],
)
def test_torch_matches_numpy_forward(tmp_path, task, activation, dtype, spread):
    """float32 with weights of evolved size (+-0.1), float64 with any weights: agreement to 1e-6."""
    arch = architecture(task)
    space = UnifiedSpace([arch])
    genes = np.random.default_rng(0).uniform(0.5 - spread, 0.5 + spread, space.dim)
    params = space.decode_flat(genes, 0, dtype)
    assert params.size == param_count(arch)
    policy = MLPPolicy(arch, params, activation, dtype)
    obs = np.random.default_rng(1).normal(size=(64, 39)).astype(dtype)
    expected = policy(obs)
    assert np.abs(expected).max() > 0.05  # not a trivially zero output
    module = to_torch(arch, params, activation, dtype)
    with torch.no_grad():
        got = module(torch.from_numpy(obs)).numpy()
    np.testing.assert_allclose(got, expected, atol=1e-6)
    path = export_torchscript(tmp_path / "policy.pt", arch, params, activation, dtype)
    loaded = torch.jit.load(path)
    with torch.no_grad():
        np.testing.assert_allclose(loaded(torch.from_numpy(obs)).numpy(), expected, atol=1e-6)
    np.testing.assert_allclose(policy(obs[0]), expected[0], atol=1e-6)


def test_relu_linear_is_relu_hidden_layers_and_a_linear_output_clipped_to_the_action_box():
    arch = (39, 16, 4)
    rng = np.random.default_rng(2)
    params = rng.normal(size=param_count(arch))
    w1, b1 = params[: 16 * 39].reshape(16, 39), params[16 * 39 : 16 * 40]
    w2, b2 = params[16 * 40 : 16 * 40 + 64].reshape(4, 16), params[16 * 40 + 64 :]
    obs = rng.normal(size=(50, 39))
    raw = np.maximum(obs @ w1.T + b1, 0.0) @ w2.T + b2
    got = MLPPolicy(arch, params, "relu_linear", np.float64)(obs)
    np.testing.assert_allclose(got, np.clip(raw, -1, 1), rtol=1e-12)
    assert np.any(np.abs(raw) > 1) and np.any((np.abs(raw) < 0.9) & (np.abs(raw) > 0.1))  # both regimes seen


def test_policy_rejects_bad_parameters():
    arch = architecture("reach-v3")
    with pytest.raises(ValueError, match="needs"):
        MLPPolicy(arch, np.zeros(10))
    bad = np.zeros(param_count(arch))
    bad[0] = np.inf
    with pytest.raises(ValueError, match="NaN or Inf"):
        MLPPolicy(arch, bad)
