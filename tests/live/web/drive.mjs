// Drives the test page in an already running Chromium over the DevTools protocol (playwright-core,
// no browser download: it attaches to the Debian chromium the test started).
//
// node drive.mjs CDP_URL PAGE_URL SCREENSHOT.png TIMEOUT_S
//
// Prints JSON lines on stdout: {"stage": ...} whenever the page's stage changes, {"console": ...}
// for the page's console, and at the end {"result": window.liveResult} after saving the
// screenshot. Exit 0 when the page reached "done", 1 otherwise.
import { chromium } from "playwright-core";

const [cdpUrl, pageUrl, screenshot, timeoutArg] = process.argv.slice(2);
const timeoutMs = Number(timeoutArg ?? "120") * 1000;
const print = (obj) => process.stdout.write(`${JSON.stringify(obj)}\n`);

const browser = await chromium.connectOverCDP(cdpUrl);
let code = 1;
try {
  const context = browser.contexts()[0] ?? (await browser.newContext());
  const page = await context.newPage();
  page.on("console", (m) => print({ console: `${m.type()}: ${m.text()}` }));
  page.on("pageerror", (e) => print({ pageerror: String(e) }));
  await page.setViewportSize({ width: 980, height: 540 });
  await page.goto(pageUrl);
  const deadline = Date.now() + timeoutMs;
  let stage = null;
  while (Date.now() < deadline) {
    const now = await page.evaluate(() => window.liveResult?.stage ?? null);
    if (now !== stage) {
      stage = now;
      print({ stage });
    }
    if (stage === "done" || stage === "failed") break;
    await page.waitForTimeout(100);
  }
  await page.waitForTimeout(300); // one more redraw of the plot (every 100 ms)
  await page.screenshot({ path: screenshot });
  const result = await page.evaluate(() => window.liveResult);
  print({ result });
  code = stage === "done" ? 0 : 1;
} finally {
  await browser.close();
}
process.exit(code);
