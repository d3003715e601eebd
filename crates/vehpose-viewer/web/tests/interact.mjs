// Drives the served viewer in headless Chromium the way a person would and fails on the
// first control that does not do its job: sample stepping (buttons, keys, list), play and
// pause, the time slider, the toggles, the camera buttons, orbit and zoom.
//
// node interact.mjs URL CHROMIUM NODE_MODULES — run by the crate's tests, which serve a
// set of 3 samples whose observed window is 10 frames and forecast 10 frames.

import { createRequire } from 'node:module';
import assert from 'node:assert/strict';

const [url, executablePath, modules] = process.argv.slice(2);
const require = createRequire(`${modules}/`);
const { chromium } = require('playwright-core');

const browser = await chromium.launch({
  executablePath,
  args: [
    '--no-sandbox',
    '--use-angle=swiftshader',
    '--enable-unsafe-swiftshader',
    '--disable-background-networking',
    '--disable-component-update',
    '--disable-sync',
  ],
});
const errors = [];
try {
  const page = await browser.newPage({ viewport: { width: 1100, height: 700 } });
  page.on('pageerror', (e) => errors.push(e.message));
  page.on('console', (m) => m.type() === 'error' && errors.push(m.text()));
  const ready = (k) => page.waitForSelector(`body[data-ready="1"][data-sample="${k}"]`, { timeout: 20000 });
  const frame = async () => Number(await page.inputValue('#time'));
  await page.goto(url);
  await ready(0);

  // Stepping through the samples: buttons, keys (wrapping round), the list.
  await page.click('#next');
  await ready(1);
  await page.keyboard.press('n');
  await ready(2);
  await page.keyboard.press('n');
  await ready(0);
  await page.keyboard.press('p');
  await ready(2);
  await page.selectOption('#sample', '1');
  await ready(1);
  assert.match(await page.textContent('#status'), /sample 2 of 3/);

  // Play advances the time; pause holds it.
  await page.click('#play'); // it starts playing: pause
  assert.match(await page.textContent('#play'), /play/);
  const held = await frame();
  await page.waitForTimeout(700);
  assert.equal(await frame(), held, 'paused time moved');
  await page.click('#play');
  await page.waitForFunction((f) => Number(document.getElementById('time').value) !== f, held, { timeout: 10000 });
  await page.keyboard.press(' ');
  assert.match(await page.textContent('#play'), /play/);

  // The slider and the arrow keys set the frame; the clock and the errors follow.
  await page.fill('#time', '15');
  await page.dispatchEvent('#time', 'input');
  assert.match(await page.textContent('#clock'), /frame 16\/20 .* \+0\.60 s \(forecast\)/);
  assert.notEqual(await page.textContent('#now-0'), '–');
  await page.keyboard.press('ArrowLeft');
  assert.equal(await frame(), 14);
  await page.fill('#time', '3');
  await page.dispatchEvent('#time', 'input');
  assert.match(await page.textContent('#clock'), /observed/);
  assert.equal(await page.textContent('#now-0'), '–');

  // The toggles show and hide their layers.
  await page.fill('#time', '19');
  await page.dispatchEvent('#time', 'input');
  const visible = () => page.evaluate(() => window.vehposeViewer.visibleLayers());
  // A stream's output (every sample with risks) has one more layer: the closest approaches.
  const risky = await page.evaluate(() => Boolean(window.vehposeViewer.meta.risk_color));
  const layers = (on, models) => ({ truth: on, models, vehicles: on, history: on, ...(risky ? { risks: on } : {}) });
  assert.deepEqual(await visible(), layers(true, [true, true]));
  const boxes = await page.$$('#toggles input');
  assert.equal(boxes.length, risky ? 6 : 5);
  for (const b of boxes) await b.uncheck();
  assert.deepEqual(await visible(), layers(false, [false, false]));
  await boxes[2].check();
  assert.deepEqual(await visible(), layers(false, [false, true]));
  if (risky) {
    assert.match(await page.textContent('#errors'), /closest approach.*flagged/s);
  }
  for (const b of boxes) await b.check();

  // Camera: top view looks down; orbit and zoom move the camera.
  const camera = () => page.evaluate(() => window.vehposeViewer.cameraState());
  await page.click('#top');
  const top = await camera();
  assert.ok(top.elevation > 80, `top view elevation ${top.elevation}`);
  await page.click('#reset');
  const start = await camera();
  assert.ok(start.elevation > 20 && start.elevation < 60, `reset view elevation ${start.elevation}`);
  await page.mouse.move(700, 350);
  await page.mouse.down();
  await page.mouse.move(820, 300, { steps: 8 });
  await page.mouse.up();
  await page.waitForTimeout(300);
  const orbited = await camera();
  assert.ok(Math.abs(orbited.azimuth - start.azimuth) > 5, `orbit: ${start.azimuth} → ${orbited.azimuth}`);
  await page.mouse.wheel(0, -600);
  await page.waitForTimeout(400);
  const zoomed = await camera();
  assert.ok(zoomed.distance < orbited.distance * 0.95, `zoom: ${orbited.distance} → ${zoomed.distance}`);

  assert.deepEqual(errors, [], 'the page logged errors');
  console.log('all viewer controls work');
} finally {
  await browser.close();
}
