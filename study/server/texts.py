"""The participant's texts: the study's own (``study.texts`` of the manifest, from the study TOML's
``[texts]``) or the defaults below, with ``{placeholders}`` filled from the package, rendered from
Markdown to HTML safely.

Safety: markdown-it-py in CommonMark mode with raw HTML **disabled**, so ``<script>`` or any other
tag in a text is shown as text (escaped), never run; link URLs are checked by markdown-it
(``javascript:`` and the like are refused) and links open in a new tab (the study may be inside
MTurk's frame). Placeholder values are inserted before rendering, so they are escaped too.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import lru_cache

from markdown_it import MarkdownIt
from markupsafe import Markup

from .served_study import Package

#: seconds a participant needs per trial beyond watching the video once: reading, answering
#: each question (per question) and moving on -- for the duration estimate of the texts
ANSWER_S_PER_QUESTION = 5.0
TRIAL_OVERHEAD_S = 4.0
#: consent, instructions, practice and completion together
FIXED_OVERHEAD_S = 150.0
_PLACEHOLDER = re.compile(r"\{([A-Za-z_][A-Za-z0-9_]*)\}")

DEFAULT_AD = """\
Watch **{trials} short videos** of two animated characters side by side and answer
**{questions}** about each one: {question_list}

- **You need** a computer (not a phone or tablet) with a browser window of at least
  {min_width} × {min_height} pixels, and sound is not needed.
- Each person can take part only once.
"""

DEFAULT_INSTRUCTIONS = """\
Each video shows two characters side by side, **A** on the left and **B** on the right, doing the
same movements at the same time; they differ in their **faces**. (In a few videos, which check
that you are paying attention, one character also moves differently.) In the top corner of each side a
**face inset** shows a close-up of that same character's face, so that you can see its
expressions; it is not a third character.

1. Press **Play video**. The video plays once from the start; you cannot skip ahead. You may
   replay it as often as you like.
2. **The questions unlock when the video has ended.** Answer each of the {questions} with the
   mouse, or with the keys **1**–**5** (1 = the left-most answer): the highlighted question is
   the one the next key answers.
3. Press **Next** (or Enter). Answers cannot be changed afterwards.

There are {trials} videos; the whole study takes about {minutes} minutes. Some videos check
that you are paying attention. First, one practice video (its answers are not used).
"""

DEFAULT_DEBRIEF = """\
Thank you for taking part. This study compares ways of animating a character's face from its body
movement; your answers help to find out which animation people find more natural, engaging and
expressive. If you have questions about the study, please contact the researcher{contact_sentence}.
"""

DEFAULT_CONSENT = {
    "risks": "There are no known risks beyond those of everyday computer use. Some videos move "
             "quickly; stop if you feel uncomfortable.",
    "data_use": "Your answers and viewing times are stored without your name. Your platform id is "
                "kept only to pay you and to prevent repeated participation; it is never published "
                "(exports carry only a salted hash of it). The anonymous answers are used for "
                "research and may be published as a data set.",
    "withdrawal": "Taking part is voluntary. You may stop at any time by closing the page, without "
                  "giving a reason; unfinished sessions are not used. To have your answers removed "
                  "later, contact the researcher with your platform id.",
}


@dataclass(frozen=True)
class Texts:
    """The rendered texts of one package (HTML, safe to insert into a template)."""

    ad: Markup
    consent: Markup
    instructions: Markup
    debrief: Markup
    minutes: int
    pay: str
    contact: str | None = None


@lru_cache(maxsize=1)
def _markdown() -> MarkdownIt:
    md = MarkdownIt("commonmark", {"html": False, "linkify": False, "typographer": False})
    md.enable("table")

    def link_open(self, tokens, idx, options, env):  # noqa: ANN001, ANN202 - markdown-it's rule API
        tokens[idx].attrSet("target", "_blank")
        tokens[idx].attrSet("rel", "noopener noreferrer")
        return self.renderToken(tokens, idx, options, env)

    md.add_render_rule("link_open", link_open)
    return md


def render_markdown(text: str) -> Markup:
    """Markdown to HTML with raw HTML escaped (``<script>`` shows as text)."""
    return Markup(_markdown().render(text))


def estimate_minutes(package: Package) -> int:
    """The study's duration in whole minutes: every trial's video once, the answers, the practice
    and a fixed overhead (consent, instructions, completion)."""
    stimuli = list(package.stimuli.values())
    mean_video = sum(s.duration_s for s in stimuli) / len(stimuli)
    per_trial = mean_video + TRIAL_OVERHEAD_S + ANSWER_S_PER_QUESTION * len(package.questions)
    total = (package.presentation.total_trials * per_trial + package.practice.duration_s
             + ANSWER_S_PER_QUESTION * len(package.questions) + FIXED_OVERHEAD_S)
    return max(1, math.ceil(total / 60))


def _pay(package: Package) -> str | None:
    reward = package.platforms.get("mturk", {}).get("reward")
    return f"${reward}" if reward else None


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def fill(text: str, values: dict[str, str]) -> str:
    """Replace each known ``{name}``; anything else in braces stays as written."""
    return _PLACEHOLDER.sub(lambda m: values.get(m.group(1), m.group(0)), text)


def placeholder_values(package: Package, min_viewport: tuple[int, int]) -> dict[str, str]:
    """The values of every placeholder of docs/study_toml.md ``[texts]`` for this package."""
    consent = package.texts.consent
    minutes = estimate_minutes(package)
    pay = consent.get("pay") or _pay(package) or "as shown on the platform"
    questions = [q.text for q in package.questions]
    return {
        "title": package.title,
        "trials": str(package.presentation.total_trials),
        "questions": _plural(len(questions), "question"),
        "question_list": "; ".join(f"*{q}*" for q in questions),
        "minutes": str(minutes),
        "duration": consent.get("duration") or f"about {minutes} minutes",
        "pay": pay,
        "min_width": str(min_viewport[0]),
        "min_height": str(min_viewport[1]),
        **{k: consent.get(k, "") for k in ("researcher", "contact", "institution", "approval")},
    }


def default_consent(package: Package) -> str:
    """The consent text made of the study's consent parts (each missing part: a default or left out)."""
    consent = package.texts.consent
    who = ", ".join(v for v in (consent.get("researcher"), consent.get("institution")) if v)
    lines = ["**Study:** {title}"]
    if who:
        lines.append(f"**Researcher:** {who}")
    if consent.get("contact"):
        lines.append(f"**Contact:** {consent['contact']}")
    if consent.get("approval"):
        lines.append(f"**Ethics approval:** {consent['approval']}")
    pay = ("**Pay.** {pay} on completion." if consent.get("pay") or _pay(package)
           else "**Pay.** The amount shown on the platform, paid on completion.")
    body = ["  \n".join(lines),
            "**What you will do.** This is a research study about how people perceive animated "
            "characters. You will watch {trials} short videos and answer {questions} about each "
            "one. It takes {duration}.",
            pay]
    for key, title in (("risks", "Risks"), ("data_use", "Your data"), ("withdrawal", "Withdrawal")):
        body.append(f"**{title}.** " + consent.get(key, DEFAULT_CONSENT[key]))
    body.append("By clicking **I agree** you confirm that you are at least 18 years old, have read "
                "this information and agree to take part.")
    return "\n\n".join(body)


def texts_for(package: Package, min_viewport: tuple[int, int]) -> Texts:
    """Every participant text of ``package``, filled and rendered."""
    values = placeholder_values(package, min_viewport)
    own = package.texts
    contact = own.consent.get("contact")
    # without a contact the sentence says how to reach the researcher anyway (never a bare
    # "contact the researcher"); b2f study check / serve refuse such a package for a real launch
    values_debrief = {**values, "contact_sentence": f" ({contact})" if contact
                      else " through the platform you took part on (its message system)"}
    consent = own.consent.get("text") or default_consent(package)
    return Texts(
        ad=render_markdown(fill(own.ad or DEFAULT_AD, values)),
        consent=render_markdown(fill(consent, values)),
        instructions=render_markdown(fill(own.instructions or DEFAULT_INSTRUCTIONS, values)),
        debrief=render_markdown(fill(own.debrief or DEFAULT_DEBRIEF, values_debrief)),
        minutes=estimate_minutes(package),
        pay=values["pay"],
        contact=contact,
    )
