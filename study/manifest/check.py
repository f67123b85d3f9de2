"""Checking a built study package (``b2f study check DIR``, ``study.manifest.cli``).

Checks that the manifest loads (schema, both side orders of every pair, derangements without a
fixed point), that every video and poster is present with the recorded size and SHA-256, that
each video decodes as H.264 yuv420p with the recorded frame count, size, frame rate and duration
(ffprobe, else imageio-ffmpeg), that no other file sits in ``videos/``, that the contact sheet
exists, and that the consent names the researcher, a contact and the ethics approval
(a warning for a package built as a pilot, ``[study] pilot = true``, or with
``--allow-incomplete-consent``). Exit code 0 when the package
is sound, 1 when a problem was found (the command's exit code).
"""

from __future__ import annotations

import json
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from contracts.files import sha256_file
from contracts.ood import OOD_Z, out_of_range
from study.manifest.media import probe_video
from study.manifest.model import Manifest, consent_refusal, derangement_problem
from study.manifest.reader import load_manifest

DURATION_TOLERANCE_S = 0.05


@dataclass
class CheckReport:
    """The outcome of a package check: ``problems`` (fatal) and a summary ``rows`` table."""

    package: Path
    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    rows: list[dict[str, object]] = field(default_factory=list)
    manifest: Manifest | None = None

    @property
    def ok(self) -> bool:
        return not self.problems


def _check_file(report: CheckReport, root: Path, rel: str, size: int | None, sha: str | None,
                what: str) -> bool:
    path = root / rel
    if not path.is_file():
        report.problems.append(f"{what}: {rel} is missing")
        return False
    if size is not None and size and path.stat().st_size != size:
        report.problems.append(f"{what}: {rel} has {path.stat().st_size} bytes, manifest says {size}")
        return False
    if sha is not None and sha256_file(path) != sha:
        report.problems.append(f"{what}: {rel} does not match its sha256 (modified or corrupt)")
        return False
    return True


def _check_video(report: CheckReport, root: Path, rel: str, frames: int, width: int, height: int,
                 fps: int, duration_s: float, what: str) -> None:
    try:
        p = probe_video(root / rel)
    except (ValueError, OSError, RuntimeError, subprocess.SubprocessError) as exc:
        report.problems.append(f"{what}: {rel} does not decode ({exc})")
        return
    if p.frames != frames:
        report.problems.append(f"{what}: {rel} has {p.frames} frames, manifest says {frames}")
    if (p.width, p.height) != (width, height):
        report.problems.append(f"{what}: {rel} is {p.width}x{p.height}, manifest says {width}x{height}")
    if abs(p.fps - fps) > 1e-3:
        report.problems.append(f"{what}: {rel} plays at {p.fps:g} fps, manifest says {fps}")
    if abs(frames / fps - duration_s) > DURATION_TOLERANCE_S:
        report.problems.append(f"{what}: duration_s {duration_s} disagrees with {frames} frames at {fps} fps")
    if p.codec is not None and p.codec != "h264":
        report.problems.append(f"{what}: {rel} is {p.codec}, not H.264")
    if p.faststart is False:
        report.problems.append(f"{what}: {rel} is not +faststart (moov after mdat)")
    if p.pix_fmt is not None and p.pix_fmt != "yuv420p":
        report.problems.append(f"{what}: {rel} is {p.pix_fmt}, not yuv420p")


def consent_problem(manifest: Manifest) -> str | None:
    """What the consent lacks for participants to reach the researcher (the server's rule,
    ``consent_refusal``), or ``None``."""
    problem = consent_refusal(manifest.study.texts)
    return None if problem is None else f"consent: {problem}"


def check_package(package_dir: str | Path, verify_hashes: bool = True, decode: bool = True,
                  require_consent: bool = False) -> CheckReport:
    """Check a study package; problems are collected, never raised (except a missing folder).
    A consent without researcher, contact and approval is a warning, or a problem with
    ``require_consent`` (what ``b2f study check`` does unless ``--allow-incomplete-consent``)."""
    root = Path(package_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such study package folder")
    report = CheckReport(package=root)
    try:
        manifest = load_manifest(root)
    except (ValueError, FileNotFoundError) as exc:
        report.problems.append(str(exc))
        return report
    report.manifest = manifest
    consent = consent_problem(manifest)
    if consent:  # the server serves a pilot package's incomplete consent too (with a warning)
        (report.problems if require_consent and not manifest.study.pilot else report.warnings).append(consent)
    _check_experiments(report, manifest)
    _check_clips_ood(report, manifest)
    _check_side_orders(report, manifest)
    _check_files(report, manifest, root, verify_hashes, decode)
    report.rows = _summary_rows(manifest)
    return report


def _check_experiments(report: CheckReport, manifest: Manifest) -> None:
    """Derangements without a fixed point, and stimuli for every clip of every experiment."""
    for exp in manifest.experiments:
        if exp.derangement is not None:
            problem = derangement_problem(exp.derangement, exp.clips)
            if problem:
                report.problems.append(f"experiment {exp.name}: derangement: {problem}")
        if "misaligned" in (exp.method, exp.baseline) and exp.derangement is None:
            report.problems.append(f"experiment {exp.name}: a misaligned condition without a derangement")
        pairs = manifest.pairs(exp.name, "main")
        if exp.design in ("tournament", "appropriateness"):  # pairs <exp>:<clip>:<systems>
            shown = {m["A"].clip for m in pairs.values() if "A" in m and m["A"].experiment == exp.name}
            missing = [c for c in exp.clips if c not in shown]
        else:
            missing = [c for c in exp.clips if f"{exp.name}:{c}" not in pairs]
        if missing:
            report.problems.append(f"experiment {exp.name}: no stimuli for clip(s) {', '.join(missing)}")


def _check_clips_ood(report: CheckReport, manifest: Manifest) -> None:
    """A warning for each clip whose body lies out of the model's training range."""
    for cid, rec in sorted((manifest.clips or {}).items()):
        share = (rec.ood or {}).get("share")
        if share is not None and out_of_range(share):
            report.warnings.append(
                f"clip {cid} ({rec.source}): {100 * share:.1f} % of its body feature values lie beyond {OOD_Z:g} sigma of "
                f"the model's training bodies (max {rec.ood.get('max_z', float('nan')):.0f} sigma): out of the "
                "model's range, its B2F face may stand still"
            )


def _check_side_orders(report: CheckReport, manifest: Manifest) -> None:
    sides: dict[str, set[str]] = {}
    for stim in manifest.stimuli:
        sides.setdefault(stim.pair, set()).add(stim.method_side)
    for pair, got in sides.items():
        if got != {"A", "B"}:
            report.problems.append(f"pair {pair}: side orders {sorted(got)}, expected A and B")


def _check_files(report: CheckReport, manifest: Manifest, root: Path, verify_hashes: bool, decode: bool) -> None:
    """Every video and poster present (size, hash, decoding), the practice, the contact sheet, and
    no stale video."""
    checked: set[str] = set()
    for stim in manifest.stimuli:
        what = f"stimulus {stim.id} ({stim.pair}, method on {stim.method_side})"
        if stim.file not in checked:
            checked.add(stim.file)
            if _check_file(report, root, stim.file, stim.bytes, stim.sha256 if verify_hashes else None, what) and decode:
                _check_video(report, root, stim.file, stim.frames, stim.width, stim.height, stim.fps,
                             stim.duration_s, what)
        if stim.poster:
            _check_file(report, root, stim.poster, None, None, what)
    if manifest.practice is None:
        report.problems.append("practice: the package has no practice trial (the server needs one)")
    else:
        p = manifest.practice
        if _check_file(report, root, p.file, p.bytes, p.sha256 if verify_hashes else None, "practice") and decode:
            _check_video(report, root, p.file, p.frames, p.width, p.height, p.fps, p.duration_s, "practice")
        if p.poster:
            _check_file(report, root, p.poster, None, None, "practice")
    if manifest.contact_sheet and not (root / manifest.contact_sheet).is_file():
        report.problems.append(f"contact sheet {manifest.contact_sheet} is missing")
    listed = {s.file for s in manifest.stimuli} | ({manifest.practice.file} if manifest.practice else set())
    for path in sorted((root / "videos").glob("*")) if (root / "videos").is_dir() else []:
        if f"videos/{path.name}" not in listed:
            report.warnings.append(f"videos/{path.name} is not in the manifest (stale file)")


def _summary_rows(manifest: Manifest) -> list[dict[str, object]]:
    """One row per (experiment, kind, baseline): pairs, videos, seconds, MB."""
    groups: dict[tuple[str, str, str], list] = {}
    for stim in manifest.stimuli:
        groups.setdefault((stim.experiment or "(all)", stim.kind, stim.baseline), []).append(stim)
    return [{"experiment": exp, "kind": kind, "baseline": baseline,
             "pairs": len({s.pair for s in members}), "videos": len(members),
             "seconds": round(sum(s.duration_s for s in members), 1),
             "MB": round(sum(s.bytes for s in members) / 1e6, 2)}
            for (exp, kind, baseline), members in groups.items()]


def format_table(rows: list[dict[str, object]]) -> str:
    """A plain-text table of ``rows`` (same keys in each)."""
    if not rows:
        return "(no stimuli)"
    cols = list(rows[0])
    widths = {c: max(len(c), *(len(str(r[c])) for r in rows)) for c in cols}
    lines = ["  ".join(c.ljust(widths[c]) for c in cols), "  ".join("-" * widths[c] for c in cols)]
    lines += ["  ".join(str(r[c]).ljust(widths[c]) for c in cols) for r in rows]
    return "\n".join(lines)


def audit_summary(package_dir: str | Path) -> str:
    """The summary line of the package's stimulus audit (``PKG/audit/audit.json``, written by
    ``b2f study audit``), or a line saying it has not been run."""
    path = Path(package_dir) / "audit" / "audit.json"
    if not path.is_file():
        return f"audit: not run (b2f study audit {package_dir})"
    try:
        return str(json.loads(path.read_text())["summary"])
    except (ValueError, KeyError):
        return f"audit: {path} is unreadable; rerun b2f study audit {package_dir}"
