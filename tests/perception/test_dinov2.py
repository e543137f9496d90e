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


def test_pos_embed_interpolated_bicubically_to_16x16():
    m = DinoViTS14().init_random(torch.Generator().manual_seed(0))
    pe = m.interpolated_pos_embed(16, 16)
    assert pe.shape == (1, 257, 384)
    grid = m.pos_embed[:, 1:].reshape(1, 37, 37, 384).permute(0, 3, 1, 2)
    ref = torch.nn.functional.interpolate(grid, size=(16, 16), mode="bicubic", align_corners=False)
    assert torch.allclose(pe[:, 1:], ref.permute(0, 2, 3, 1).reshape(1, 256, 384))
    assert torch.equal(pe[:, :1], m.pos_embed[:, :1])


def test_hub_cache_is_used(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    ck = tmp_path / "hub" / "checkpoints"
    ck.mkdir(parents=True)
    write_checkpoint(ck / "dinov2_vits14_pretrain.pth", seed=3)
    assert dinov2.cached_weights_path() is not None
    assert get_backbone("auto").name == "dinov2-vits14"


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
