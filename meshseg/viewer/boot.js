// Inflate the embedded payloads, give three.js and the viewer blob: URLs, then start the viewer.
(function () {
  "use strict";
  const status = document.getElementById("status");
  function fail(err) {
    status.textContent = "Could not show the mesh: " + (err && err.message ? err.message : err);
    status.className = "error";
    console.error(err);
  }
  function bytesOf(id) {
    const el = document.getElementById(id);
    if (!el) throw new Error("missing payload " + id);
    const text = atob(el.textContent.trim());
    const out = new Uint8Array(text.length);
    for (let i = 0; i < text.length; i++) out[i] = text.charCodeAt(i);
    return out;
  }
  async function inflate(id) {
    const stream = new Blob([bytesOf(id)]).stream().pipeThrough(new DecompressionStream("deflate"));
    return await new Response(stream).arrayBuffer();
  }
  window.meshsegInflate = inflate;
  const decoder = new TextDecoder();
  const text = async (id) => decoder.decode(await inflate(id));
  const module = (source) => URL.createObjectURL(new Blob([source], { type: "text/javascript" }));
  (async function () {
    const core = module(await text("lib-three-core"));
    const three = module((await text("lib-three")).split('"./three.core.min.js"').join(JSON.stringify(core)));
    const orbit = module(await text("lib-orbit"));
    const map = document.createElement("script");
    map.type = "importmap";
    map.textContent = JSON.stringify({ imports: { three: three, "three/addons/controls/OrbitControls.js": orbit } });
    document.head.appendChild(map);
    const app = await import(module(await text("lib-app")));
    await app.start();
  })().catch(fail);
})();
