"""Debian's headless chromium, driven by Playwright through ``executable_path`` (no browser download)."""

from __future__ import annotations

import shutil

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
# A generous bound for a page to come up under load: a limit, not a timing.
PAGE_TIMEOUT_MS = 180_000


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None:
        pytest.fail("Debian's chromium must be installed (scripts/test.sh installs it)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        # SwiftShader gives headless Chromium a software WebGL for the 3D views.
        b = p.chromium.launch(executable_path=CHROMIUM,
                              args=["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox"])
        yield b
        b.close()


def open_page(browser, url: str, allowed: tuple[str, ...]):
    """Load ``url``; return the page, its console errors and its requests outside ``allowed``."""
    page = browser.new_page(viewport={"width": 1400, "height": 1000}, accept_downloads=True)
    errors: list[str] = []
    outside: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("request", lambda r: outside.append(r.url) if not r.url.startswith(allowed) else None)
    # A busy machine can take tens of seconds to parse a page with Plotly inline and to
    # start SwiftShader; the tests then wait on the page's own ready flag, not on "load".
    page.goto(url, wait_until="domcontentloaded", timeout=PAGE_TIMEOUT_MS)
    return page, errors, outside


def choose_and_save(page, key: str, group: str, target):
    """On a review page, pick ``group`` for the model ``key`` and save the choices to ``target``."""
    article = page.locator(f"article[data-key='{key}']")
    article.locator(f"button.choice[data-group='{group}']").click()
    assert article.get_attribute("data-chosen") == group
    return save(page, target)


def save(page, target):
    """Press "Save choices" on a review page; the file it writes, at ``target``."""
    with page.expect_download() as download:
        page.click("#save-overrides")
    download.value.save_as(target)
    return target


def pressed_entries(page) -> dict:
    """Per model key, the BOP entry of the choice whose button is pressed (what the page says is chosen)."""
    data = page.evaluate("JSON.parse(document.getElementById('pimech-data').textContent)")
    out = {}
    for model in data["models"]:
        article = page.locator(f"article[data-key='{model['key']}']")
        pressed = article.locator(".choices button.choice[aria-pressed='true']")
        assert pressed.count() == 1
        group = pressed.get_attribute("data-group")
        assert article.get_attribute("data-chosen") == group
        entry = next(c["symmetries"] for c in model["choices"] if c["group"] == group)
        out[model["key"]] = {"symmetries_discrete": entry.get("symmetries_discrete", []),
                             "symmetries_continuous": entry.get("symmetries_continuous", [])}
    return out
