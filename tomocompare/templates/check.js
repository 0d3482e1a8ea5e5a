window.addEventListener('load', function () {
  var imgs = document.images, bad = 0, body = document.body;
  for (var i = 0; i < imgs.length; i++) {
    var ok = imgs[i].complete && imgs[i].naturalWidth > 0;
    imgs[i].setAttribute('data-loaded', ok ? '1' : '0');
    if (!ok) bad++;
  }
  body.setAttribute('data-images-total', imgs.length);
  body.setAttribute('data-images-bad', bad);
  body.setAttribute('data-viewport-width', window.innerWidth);
  body.setAttribute('data-viewport-height', window.innerHeight);
  var marked = document.querySelectorAll('[data-measure]');
  for (var j = 0; j < marked.length; j++) {
    var name = marked[j].getAttribute('data-measure'), r = marked[j].getBoundingClientRect();
    body.setAttribute('data-' + name + '-top', Math.round(r.top));
    body.setAttribute('data-' + name + '-bottom', Math.round(r.bottom));
    body.setAttribute('data-' + name + '-left', Math.round(r.left));
    body.setAttribute('data-' + name + '-right', Math.round(r.right));
  }
});
