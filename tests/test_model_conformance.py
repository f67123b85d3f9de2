"""Faithful variant vs the authors' code: ../shared/reference/b2f_official_conformance.pt
(produced by running github.com/jbok6825/B2F f85e7ed, see reference/README.md §1) and
b2f_metrics_conformance.pt (§4). Tolerances are the README's: atol 1e-5, rtol 1e-4."""

from __future__ import annotations

import math
import pickle
import subprocess
import sys

import pytest
import torch
import torch.nn.functional as F

from b2f.evaluation.metrics import jaw_angle_error_percent, l2_error, std_difference
from b2f.model.layers import same_positions
from b2f.motion.face import INTERNAL_FROM_OFFICIAL, from_official_order, to_official_order
from b2f.official.unpickler import read_module_state_dict
from b2f.official.weights import (
    load_official_state_dict,
    map_official_key,
    official_to_model,
)
from b2f.training import losses

TOL = dict(atol=1e-5, rtol=1e-4)


@pytest.fixture(scope="module")
def ref(reference_dir):
    return torch.load(reference_dir / "b2f_official_conformance.pt", weights_only=True)


@pytest.fixture(scope="module")
def model(ref):
    return official_to_model(ref["state_dict"])


def test_key_map_covers_all_official_keys(ref, model):
    sd = ref["state_dict"]
    assert len(sd) == 242  # OFFICIAL_B2F.md §12.1
    mapped = {map_official_key(k) for k in sd} - {None}
    assert mapped == set(model.state_dict())
    with pytest.raises(ValueError, match="unexpected key"):
        map_official_key("emotionEncoder.extra.weight")


def test_face_order_permutation_matches_data_layer():
    x = torch.arange(53.0)
    assert torch.equal(x[INTERNAL_FROM_OFFICIAL], from_official_order(x))


def test_positional_tables_equal_official_buffers(ref, model):
    for key, ours in (("faceContentEncoder.pos_encoder.pe", model.face_encoder),
                      ("bodyContentEncoder.pos_encoder.pe", model.body_encoder)):
        theirs = ref["state_dict"][key][0]
        # equal within an ulp of the frequencies (CPUs differ in torch.exp's last bit; see
        # same_positions); the rows a clip uses within the README's 1e-5
        assert same_positions(ours.positions.pe, theirs), key
        torch.testing.assert_close(ours.positions.pe[:300], theirs[:300], atol=1e-5, rtol=0)


def test_a_table_of_another_formula_is_refused(ref):
    sd = dict(ref["state_dict"])
    key = "bodyContentEncoder.pos_encoder.pe"
    pe = sd[key].clone()
    width = pe.shape[-1]
    pos = torch.arange(pe.shape[1], dtype=torch.float32)[:, None]
    freq = torch.exp(torch.arange(0, width, 2, dtype=torch.float32) * (-math.log(1000.0) / width))  # base 1000
    pe[0, :, 0::2], pe[0, :, 1::2] = torch.sin(pos * freq), torch.cos(pos * freq)
    with pytest.raises(ValueError, match="positional table differs"):
        official_to_model({**sd, key: pe})
    # a frequency one float32 ulp off (another CPU's exp) is the same table
    freq = torch.exp(torch.arange(0, width, 2, dtype=torch.float32) * (-math.log(10000.0) / width))
    freq = torch.nextafter(freq, torch.full_like(freq, 2.0))
    pe[0, :, 0::2], pe[0, :, 1::2] = torch.sin(pos * freq), torch.cos(pos * freq)
    assert official_to_model({**sd, key: pe}) is not None


@torch.no_grad()
def test_argmax_style_batch_of_two(ref, model):
    # faithful reproduces even the batch-axis behaviour (decoder across samples, pe by slot)
    r = ref["outputs"]["infer_argmax_style"]
    out = model(ref["inputs"]["body"], style_embedding=r["style_embedding_used"])
    torch.testing.assert_close(out.body_content, r["body_content_embedding"], **TOL)
    trunk = model.body_encoder.trunk(ref["inputs"]["body"])
    torch.testing.assert_close(trunk.transpose(0, 1), r["body_seq_encoder_out_TBD"], **TOL)
    torch.testing.assert_close(out.generator.tgt.transpose(0, 1), r["decoder_tgt_TBD"], **TOL)
    torch.testing.assert_close(out.generator.memory, r["decoder_memory_BTD"], **TOL)
    torch.testing.assert_close(out.generator.hidden.transpose(0, 1), r["decoder_output_TBD"], **TOL)
    torch.testing.assert_close(to_official_order(out.face), r["face_output"], **TOL)


@torch.no_grad()
def test_argmax_style_single_samples(ref, model):
    for i, r in enumerate(ref["outputs"]["infer_argmax_style_single"]):
        out = model(ref["inputs"]["body"][i:i + 1], style_embedding=r["style_embedding_used"])
        torch.testing.assert_close(to_official_order(out.face), r["face_output"], **TOL)
        torch.testing.assert_close(out.body_content, r["body_content_embedding"], **TOL)


@torch.no_grad()
@pytest.mark.parametrize("entry, body, style", [
    ("infer_official_gumbel", "body", "style_reference"),
    ("infer_var_len_official_gumbel", "body_var_len", "style_var_len"),
])
def test_official_gumbel_inference_with_recorded_noise(ref, model, entry, body, style):
    r = ref["outputs"][entry]
    noise = r["gumbel_noise"]
    out = model(ref["inputs"][body], from_official_order(ref["inputs"][style]), style_mode="sample",
                noise=(noise, None))
    torch.testing.assert_close(out.style.pooled, r["style_encoder_pooled"], **TOL)
    torch.testing.assert_close(out.style.logits, r["style_logits"], **TOL)
    torch.testing.assert_close(out.style_embedding, r["style_embedding_used"], **TOL)
    torch.testing.assert_close(to_official_order(out.face), r["face_output"], **TOL)


@torch.no_grad()
def test_style_encoder_hard_true(ref, model):
    r = ref["outputs"]["style_encoder_hard_true"]
    s = model.encode_style(from_official_order(ref["inputs"]["style_reference"]), mode="sample",
                           tau=1e-6, hard=True, noise=r["gumbel_noise"])
    torch.testing.assert_close(s.logits, r["logits"], **TOL)
    assert torch.equal(s.embedding, r["embedding"])


@torch.no_grad()
def test_argmax_onehot_matches_reference(ref, model):
    s = model.encode_style(from_official_order(ref["inputs"]["style_reference"]), mode="argmax")
    assert torch.equal(s.embedding, ref["outputs"]["style_embedding_argmax_onehot"])


@torch.no_grad()
def test_training_forward_and_losses(ref, model):
    r = ref["outputs"]["train_forward_eval_mode"]
    calls = r["gumbel_calls"]
    face = from_official_order(ref["inputs"]["face_content"])
    out = model(ref["inputs"]["body"], from_official_order(ref["inputs"]["style_reference"]), face=face,
                style_mode="sample", noise=(calls[0]["gumbel_noise"], calls[1]["gumbel_noise"]))
    torch.testing.assert_close(to_official_order(out.face), r["blendshape_output"], **TOL)
    torch.testing.assert_close(out.face_content, r["faceContentEmbedding"], **TOL)
    torch.testing.assert_close(out.output_face_content, r["outputFaceContentEmbedding"], **TOL)
    torch.testing.assert_close(out.output_style.embedding, r["outputFaceStyleEmbedding"], **TOL)
    torch.testing.assert_close(out.output_style.logits, r["out_mu"], **TOL)
    L = r["losses"]
    got = {
        "recon_jaw_weight_1000": losses.recon_loss(out.face, face, 1000.0),
        "recon_expr_mse": F.mse_loss(out.face[..., :50], face[..., :50]),
        "recon_jaw_mse": F.mse_loss(out.face[..., 50:], face[..., 50:]),
        "align": losses.align_loss(out.face_content, out.body_content),
        "consistency_content": losses.l2_distance(out.face_content, out.output_face_content),
        "consistency_style": losses.l2_distance(out.style.embedding, out.output_style.embedding),
        "kl_uniform": losses.kl_uniform(out.style.logits),
    }
    for k, v in got.items():
        assert float(v) == pytest.approx(L[k], rel=1e-4), k


def test_kl_schedule_matches_official_list(ref):
    # the authors' loop: epochs 1, 3, ..., 299 with total = 301
    for epoch, value in ref["schedules"]["value_passed_as_jaw_weight_per_loop_epoch"]:
        assert losses.kl_schedule(epoch, 301) == pytest.approx(value, abs=1e-12)


def test_biased_mask_matches_official(ref):
    from b2f.model.layers import alibi_slopes, biased_causal_mask, diagonal_block_mask

    m = ref["masks"]
    torch.testing.assert_close(alibi_slopes(4), m["alibi_slopes_4_heads"])
    assert torch.equal(biased_causal_mask(4, 64, 30), m["biased_mask_first_64"])
    assert torch.equal(diagonal_block_mask(5), m["enc_dec_mask_5x5_bool_True_means_blocked"])


def test_metrics_conformance(reference_dir):
    d = torch.load(reference_dir / "b2f_metrics_conformance.pt", weights_only=True)
    i, r = d["inputs"], d["results"]
    assert l2_error(i["pred_expr"].numpy(), i["gt_expr"].numpy()) == pytest.approx(r["get_mean_l2norm"], rel=1e-9)
    assert std_difference(i["pred_expr"].numpy(), i["gt_expr"].numpy()) == pytest.approx(r["compute_wfdd_per_clip"], rel=1e-9)
    assert jaw_angle_error_percent(i["pred_jaw"].numpy(), i["gt_jaw"].numpy()) == pytest.approx(
        r["get_mean_angular_difference_jaw_percent"], rel=1e-6)
    assert float(losses.l2_distance(i["l2dist_v1"].float(), i["l2dist_v2"].float())) == pytest.approx(
        r["l2distance_loss_BTD"], rel=1e-5)
    assert float(losses.l2_distance(i["l2dist_v1"][:, 0].float(), i["l2dist_v2"][:, 0].float())) == pytest.approx(
        r["l2distance_loss_BD"], rel=1e-5)


def test_import_official_cli_plain_state_dict(ref, tmp_path):
    src = tmp_path / "model_ours_state_dict.pth"
    torch.save(ref["state_dict"], src)
    out = tmp_path / "ours.pt"
    res = subprocess.run([sys.executable, "-m", "toolkit.cli", "import-official", str(src), "--out", str(out)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    from b2f.model.checkpoint import model_from_checkpoint

    m, _ = model_from_checkpoint(out)
    r = ref["outputs"]["infer_argmax_style_single"][0]
    with torch.no_grad():
        face = m(ref["inputs"]["body"][:1], style_embedding=r["style_embedding_used"]).face
    torch.testing.assert_close(to_official_order(face), r["face_output"], **TOL)


def test_lfs_pointer_is_a_clear_error(tmp_path):
    p = tmp_path / "model_ours.pth"
    p.write_text("version https://git-lfs.github.com/spec/v1\noid sha256:0fb5\nsize 203496434\n")
    with pytest.raises(ValueError, match="LFS pointer"):
        load_official_state_dict(p)


def test_module_pickle_read_without_its_classes(reference_dir):
    # the converter file is a real whole-module pickle of the authors' classes (README §2);
    # our reader must recover exactly the state dict the reference lists, without those classes.
    sd = read_module_state_dict(reference_dir / "flame_to_arkit_official.pt")
    io = torch.load(reference_dir / "flame_to_arkit_official_io.pt", weights_only=True)
    assert set(sd) == set(io["state_dict"])
    for k, v in io["state_dict"].items():
        assert torch.equal(sd[k], v), k


class _Evil:
    def __reduce__(self):
        return (exec, ("import pathlib; pathlib.Path(__import__('os').environ['B2F_EVIL']).write_text('x')",))


def test_module_pickle_reader_never_runs_code(tmp_path, monkeypatch):
    marker = tmp_path / "pwned"
    monkeypatch.setenv("B2F_EVIL", str(marker))
    bad = tmp_path / "evil.pth"
    torch.save({"w": torch.zeros(2), "x": _Evil()}, bad)
    assert b"exec" in pickle.dumps(_Evil())
    with pytest.raises(ValueError):
        load_official_state_dict(bad)
    assert not marker.exists()
