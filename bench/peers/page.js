// The peers' page (bench/peers/run.mjs drives it): plays one recording through an <audio> element into
// wawa-lipsync's AnalyserNode and on into HeadAudio's AudioWorklet, both as their READMEs set them up, and
// samples both every 10 ms of the page's clock with the element's media time. Each library's own output:
// wawa-lipsync's current viseme (processAudio() before each sample), HeadAudio's blend-shape values
// (update(dt) before each sample, its onvalue callback).
import { Lipsync } from '/modules/wawa-lipsync/dist/wawa-lipsync.es.js';
import { HeadAudio } from '/modules/@met4citizen/headaudio/dist/headaudio.min.mjs';

window.runTake = async (url) => {
  const audio = new Audio();
  audio.src = url;
  audio.preload = 'auto';
  await new Promise((ok, fail) => {
    audio.oncanplaythrough = ok;
    audio.onerror = () => fail(new Error(`cannot load ${url}`));
  });
  const wawa = new Lipsync();
  wawa.connectAudio(audio);
  const ctx = wawa.audioContext;
  await ctx.resume();
  await ctx.audioWorklet.addModule('/modules/@met4citizen/headaudio/dist/headworklet.min.mjs');
  const head = new HeadAudio(ctx, {});
  await head.loadModel('/modules/@met4citizen/headaudio/dist/model-en-mixed.bin');
  const values = {};
  head.onvalue = (key, value) => { values[key] = value; };
  wawa.analyser.connect(head);
  head.start();
  const samples = [];
  let last = performance.now();
  await audio.play();
  await new Promise((done) => {
    const tick = setInterval(() => {
      const now = performance.now();
      wawa.processAudio();
      head.update(now - last);
      last = now;
      samples.push({ t: audio.currentTime, wawa: wawa.viseme, head: { ...values } });
      if (audio.ended) {
        clearInterval(tick);
        done();
      }
    }, 10);
  });
  head.stop();
  const outputLatency = ctx.outputLatency || 0;
  await ctx.close();
  return { samples, outputLatency };
};
window.peersReady = true;
