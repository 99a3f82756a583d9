"""The review page in a real headless Chromium (Debian's chromium + chromium-driver, Selenium):
load it on a programme, find a flagged word, correct its pronunciation with the keyboard,
see the keys change, and check the lexicon file written.

Skips, naming the make target to run, where no Chromium can be driven (``make browser``)."""

from __future__ import annotations

import pytest

from bench import review_shot as shoot

from .conftest import FLAGGED

WHY = shoot.missing()
pytestmark = pytest.mark.skipif(WHY is not None, reason=f"no headless Chromium: {WHY}")


def keys_of(d, cue: int) -> list[tuple[str, str]]:
    return [(k.get_attribute("data-shape"), k.get_attribute("data-placement"))
            for k in d.find_elements("css selector", f'.cue[data-index="{cue}"] .key')]


@pytest.fixture(scope="module")
def browser():
    with shoot.Browser(1100, 900) as d:
        yield d


def test_a_flagged_word_is_corrected_and_the_keys_change(server, browser):
    from selenium.webdriver.common.keys import Keys
    d = browser
    d.get(server.url)
    shoot.wait_for(lambda: d.find_elements("css selector", ".word.flag"), what="the flagged words")
    assert "cuecast review" in d.title
    before1, before2, before3 = keys_of(d, 1), keys_of(d, 2), keys_of(d, 3)
    assert before1 and before2
    # the key pictures are the renderer's PNGs, loaded
    shoot.wait_for(lambda: d.execute_script(
        "const i=document.querySelector('.cue .key img'); return i.complete && i.naturalWidth === 120"),
        what="a key picture")

    # the keyboard: "n" goes to the next word to check
    d.find_element("css selector", "body").send_keys("n")
    focused = d.switch_to.active_element
    assert "flag" in focused.get_attribute("class")
    word = d.find_element("css selector", f'.cue[data-index="1"] .word.flag[data-word="{FLAGGED}"]')
    assert "not in lexicon" in word.text
    # Enter on the word opens it in the editor, the phonemes field focused
    while d.switch_to.active_element.get_attribute("data-word") != FLAGGED:
        d.switch_to.active_element.send_keys("n")
    d.switch_to.active_element.send_keys(Keys.ENTER)
    field = d.find_element("id", "edit-phonemes")
    assert d.switch_to.active_element == field
    assert d.find_element("id", "edit-word").get_attribute("value") == FLAGGED

    # a symbol outside the chart is refused by the page itself, and said so: nothing is sent
    field.send_keys(Keys.CONTROL, "a")
    field.send_keys("kɔvalxik", Keys.ENTER)
    status = d.find_element("id", "edit-status")
    shoot.wait_for(lambda: "error" in status.get_attribute("class"), what="the refusal")
    assert "x" in status.text and "not in the chart" in status.text
    assert field.get_attribute("aria-invalid") == "true"
    assert not server.session.lexicon_path.exists()
    assert server.refused == []                 # no request the page knew would be refused (400, 404 icon)

    field.send_keys(Keys.CONTROL, "a")
    field.send_keys("kɔvalʃik", Keys.ENTER)
    shoot.wait_for(lambda: "ok" in status.get_attribute("class"), what="the correction saved")
    assert "cue 1, 3" in status.text

    # the keys changed where the word is said, and only there
    after1 = shoot.wait_for(lambda: keys_of(d, 1) != before1 and keys_of(d, 1), what="cue 1's new keys")
    assert keys_of(d, 2) == before2 and keys_of(d, 3) != before3
    assert ("6", "2") in after1     # [ʃi]: shape 6 at the mouth, which espeak's [zi] did not have
    phon = d.find_element("css selector", f'.cue[data-index="1"] .word[data-word="{FLAGGED}"]')
    assert "/kɔvalʃik/" in phon.text and "your lexicon" in phon.text

    # the lexicon file the page wrote
    lines = server.session.lexicon_path.read_text("utf-8").splitlines()
    assert lines[-1] == f"{FLAGGED}\tk ɔ v a l ʃ i k"
    assert server.refused == []


def test_playing_a_cue_runs_the_audio_and_the_preview_follows(server, browser):
    d = browser
    d.get(server.url)
    shoot.wait_for(lambda: d.find_elements("css selector", ".cue"), what="the cues")
    body = d.find_element("css selector", "body")
    body.send_keys("j")   # from the first flagged cue (1) to cue 2
    shoot.wait_for(lambda: d.execute_script("return document.body.dataset.preview") == "2@0", 120,
                   "cue 2's preview")
    shoot.wait_for(lambda: d.execute_script("return document.body.dataset.peaks") == "1", what="the waveform")
    lo, hi = server.session.preview_window(2)
    still = d.find_element("id", "preview").get_attribute("src")
    assert "/api/preview/2/" in still
    body.send_keys("p")
    seen = set()

    def played():
        seen.add(d.find_element("id", "preview").get_attribute("src"))
        return d.execute_script("return document.getElementById('audio').currentTime") * 1000 > lo + 600
    shoot.wait_for(played, 30, "the audio to play")
    assert len(seen) >= 2   # the preview moved with the sound
    # the waveform is drawn: the overview canvas is not blank
    ink = d.execute_script("const c=document.getElementById('overview'), g=c.getContext('2d');"
                           "const px=g.getImageData(0,0,c.width,c.height).data; let n=0;"
                           "for (let i=3;i<px.length;i+=4) if (px[i]>0) n++; return n/(px.length/4);")
    assert ink > 0.2


def test_the_page_reads_at_200_percent_without_sideways_scrolling(server, browser):
    d = browser
    # 200 % zoom of a 1100 px window lays the page out in 550 CSS pixels
    d.set_window_size(550, 900)
    try:
        d.get(server.url)
        shoot.wait_for(lambda: d.find_elements("css selector", ".cue .key"), what="the cues")
        width = d.execute_script("return document.documentElement.clientWidth")
        assert width <= 560
        assert d.execute_script("return document.documentElement.scrollWidth") <= width + 1
        for sel in (".cue", "#edit-form", "#preview-panel", "#detail"):
            r = d.execute_script(f"return document.querySelector('{sel}').getBoundingClientRect().right")
            assert r <= width + 1, sel
        # every field has a label, every button a visible name
        assert d.execute_script("return [...document.querySelectorAll('input')].every(i => i.labels.length > 0)")
        assert all(b.get_attribute("textContent").strip() for b in d.find_elements("css selector", "button"))
    finally:
        d.set_window_size(1100, 900)
