import numpy as np
import pytest
import torch

from chungus_bullet.errors import UserError
from chungus_bullet.perception import dinov2
from chungus_bullet.perception.backbone import get_backbone
from chungus_bullet.perception.dinov2 import DinoV2Backbone, DinoViTS14

BLOCK_KEYS = {
    "norm1.weight": (384,), "norm1.bias": (384,),
    "attn.qkv.weight": (1152, 384), "attn.qkv.bias": (1152,),
    "attn.proj.weight": (384, 384), "attn.proj.bias": (384,),
    "ls1.gamma": (384,),
    "norm2.weight": (384,), "norm2.bias": (384,),
    "mlp.fc1.weight": (1536, 384), "mlp.fc1.bias": (1536,),
    "mlp.fc2.weight": (384, 1536), "mlp.fc2.bias": (384,),
    "ls2.gamma": (384,),
}


def official_layout() -> dict:
    keys = {"cls_token": (1, 1, 384), "pos_embed": (1, 1370, 384), "mask_token": (1, 384),
            "patch_embed.proj.weight": (384, 3, 14, 14), "patch_embed.proj.bias": (384,),
            "norm.weight": (384,), "norm.bias": (384,)}
    for i in range(12):
        for k, s in BLOCK_KEYS.items():
            keys[f"blocks.{i}.{k}"] = s
    return keys


def write_checkpoint(path, seed=0):
    g = torch.Generator().manual_seed(seed)
    sd = {k: torch.randn(s, generator=g) * 0.02 for k, s in official_layout().items()}
    torch.save(sd, path)
    return sd


def test_state_dict_matches_official_layout():
    sd = DinoViTS14().state_dict()
    assert {k: tuple(v.shape) for k, v in sd.items()} == official_layout()


def test_loads_checkpoint_in_official_layout(tmp_path):
    path = tmp_path / "dinov2_vits14_pretrain.pth"
    sd = write_checkpoint(path)
    bb = DinoV2Backbone(weights=path)
    assert torch.equal(bb.model.pos_embed, sd["pos_embed"])
    rgb = (np.random.default_rng(0).random((240, 424, 3)) * 255).astype(np.uint8)
    out = bb(rgb)
    assert out.grid.shape == (384, 16, 16) and out.class_token.shape == (384,) and out.basis is None
    assert np.isfinite(out.class_token).all()
    # final LayerNorm: each token has ~zero mean over channels when norm weight/bias are 1/0
    with torch.no_grad():
        bb.model.norm.weight.fill_(1.0)
        bb.model.norm.bias.zero_()
    out = bb(rgb)
    assert abs(float(out.grid.mean(0).abs().max())) < 1e-4


def _cubic(t: np.ndarray, a: float = -0.75) -> np.ndarray:
    """Keys' cubic convolution kernel (A = -0.75, as PyTorch's bicubic)."""
    t = np.abs(t)
    return np.where(t <= 1, ((a + 2) * t - (a + 3)) * t * t + 1,
                    np.where(t < 2, ((a * t - 5 * a) * t + 8 * a) * t - 4 * a, 0.0))


def _official_resample_matrix(n_in: int, n_out: int, offset: float = 0.1) -> np.ndarray:
    """(n_out, n_in): the official DINOv2 position-embedding resampling along one axis, restated
    from its definition: F.interpolate(bicubic, scale_factor=(n_out + offset) / n_in,
    align_corners=False, antialias=False) samples output cell i at
    src = (i + 0.5) / scale - 0.5 with four cubic taps, indices clamped to the border."""
    scale = (n_out + offset) / n_in
    M = np.zeros((n_out, n_in))
    for i in range(n_out):
        src = (i + 0.5) / scale - 0.5
        f = int(np.floor(src))
        for j in range(f - 1, f + 3):
            M[i, min(max(j, 0), n_in - 1)] += _cubic(src - j)
    return M


@pytest.mark.parametrize("gh,gw", [(16, 16), (16, 28), (37, 37), (20, 11)])
def test_pos_embed_matches_the_official_interpolation(gh, gw):
    """The official model (facebookresearch/dinov2 vision_transformer.interpolate_pos_encoding,
    interpolate_offset=0.1, antialias=False) resamples the 37x37 grid with scale factors
    (g + 0.1) / 37; a 37x37 grid is used as it is. Reference: separable bicubic in float64."""
    m = DinoViTS14().init_random(torch.Generator().manual_seed(0))
    with torch.no_grad():      # smooth weights, as trained position embeddings are
        yy, xx = np.meshgrid(np.linspace(0, 3, 37), np.linspace(0, 2, 37), indexing="ij")
        ch = np.arange(384)[:, None, None]
        smooth = np.sin(xx[None] * (1 + ch % 7) + ch) * np.cos(yy[None] * (1 + ch % 5))
        m.pos_embed[0, 1:] = torch.from_numpy(smooth.reshape(384, -1).T).float()
        m._pos_cache.clear()
    pe = m.interpolated_pos_embed(gh, gw)
    assert pe.shape == (1, 1 + gh * gw, 384)
    assert torch.equal(pe[:, :1], m.pos_embed[:, :1])
    grid = m.pos_embed[0, 1:].detach().double().numpy().reshape(37, 37, 384)
    if (gh, gw) == (37, 37):
        ref = grid
    else:
        ref = np.einsum("ia,jb,abc->ijc", _official_resample_matrix(37, gh), _official_resample_matrix(37, gw), grid)
    ours = pe[0, 1:].double().numpy().reshape(gh, gw, 384)
    assert np.abs(ours - ref).max() < 1e-5
    if (gh, gw) != (37, 37):    # the test tells the two apart: `size=` samples elsewhere
        by_size = torch.nn.functional.interpolate(m.pos_embed.detach()[:, 1:].reshape(1, 37, 37, 384).permute(0, 3, 1, 2),
                                                  size=(gh, gw), mode="bicubic", align_corners=False)
        by_size = by_size[0].permute(1, 2, 0).double().numpy()
        assert np.abs(by_size - ref).max() > 1e-2


def test_hub_cache_is_used(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    ck = tmp_path / "hub" / "checkpoints"
    ck.mkdir(parents=True)
    write_checkpoint(ck / "dinov2_vits14_pretrain.pth", seed=3)
    assert dinov2.cached_weights_path() is not None
    assert get_backbone("auto").name == "dinov2-vits14"
    bb = get_backbone("dinov2-vits14", dinov2_precision="fp32", dinov2_input=(224, 392))
    assert bb.precision == "fp32" and bb.grid_shape == (16, 28)


def test_missing_weights_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    monkeypatch.setattr(dinov2, "_online", lambda *a, **k: False)
    assert get_backbone("auto").name == "embedded-geo"
    with pytest.raises(UserError) as e:
        get_backbone("dinov2-vits14")
    assert "dinov2_vits14_pretrain.pth" in str(e.value) and str(tmp_path) in str(e.value)
    with pytest.raises(UserError):
        get_backbone("dinov2-vits14", weights=tmp_path / "nope.pth")


def test_wrong_checkpoint_is_a_user_error(tmp_path):
    p = tmp_path / "bad.pth"
    torch.save({"foo": torch.zeros(3)}, p)
    with pytest.raises(UserError):
        DinoV2Backbone(weights=p)


def test_bf16_blocks_stay_close_to_fp32():
    """precision="bf16" (the matrix products in bf16, norms and residual stream in fp32) against
    the fp32 model on one image: patch tokens within 0.5% relative, class token within 2%."""
    fp32 = DinoV2Backbone.random(0, precision="fp32")
    bf16 = DinoV2Backbone.random(0, precision="bf16")
    assert fp32.precision == "fp32" and bf16.precision == "bf16"
    rgb = (np.random.default_rng(1).random((240, 424, 3)) * 255).astype(np.uint8)
    a, b = fp32(rgb), bf16(rgb)
    assert b.grid.dtype == torch.float32
    assert float((a.grid - b.grid).norm() / a.grid.norm()) < 5e-3
    assert np.linalg.norm(a.class_token - b.class_token) / np.linalg.norm(a.class_token) < 2e-2
    with torch.no_grad():           # the cached bf16 weights follow an in-place change
        bf16.model.blocks[0].mlp.fc2.weight.mul_(2.0)
        fp32.model.blocks[0].mlp.fc2.weight.mul_(2.0)
    a, b = fp32(rgb), bf16(rgb)
    assert float((a.grid - b.grid).norm() / a.grid.norm()) < 5e-3


def test_aspect_kept_input_and_bad_settings():
    bb = DinoV2Backbone.random(0, input_shape=dinov2.ASPECT_INPUT)
    assert bb.grid_shape == (16, 28) and bb.signature == "dinov2-vits14:224x392"
    rgb = (np.random.default_rng(2).random((240, 424, 3)) * 255).astype(np.uint8)
    assert bb.prepare(rgb).shape == (224, 392, 3)
    out = bb(rgb)
    assert out.grid.shape == (384, 16, 28)
    assert DinoV2Backbone.random(0).signature == "dinov2-vits14"
    with pytest.raises(UserError):
        DinoV2Backbone.random(0, input_shape=(224, 400))
    with pytest.raises(UserError):
        DinoV2Backbone.random(0, precision="fp16")
