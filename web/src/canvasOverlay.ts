// A canvas placed on the map like an image (Leaflet's ImageOverlay keeps it
// on its bounds through pan and zoom); the canvas is redrawn in place, so a
// delta repaints pixels without re-encoding an image.
import * as L from "leaflet";

export function canvasOverlay(canvas: HTMLCanvasElement, bounds: L.LatLngBoundsExpression, opts: L.ImageOverlayOptions = {}): L.ImageOverlay {
  const Overlay = L.ImageOverlay.extend({
    _initImage(this: L.ImageOverlay & { _image: HTMLElement; _zoomAnimated: boolean; options: L.ImageOverlayOptions; _updateOpacity(): void }) {
      this._image = canvas;
      L.DomUtil.addClass(canvas, "leaflet-image-layer");
      if (this._zoomAnimated) L.DomUtil.addClass(canvas, "leaflet-zoom-animated");
      if (this.options.className) L.DomUtil.addClass(canvas, this.options.className);
      canvas.style.imageRendering = "pixelated";
      if (this.options.zIndex != null) canvas.style.zIndex = String(this.options.zIndex);
      this._updateOpacity();
    },
  });
  return new (Overlay as unknown as new (url: string, b: L.LatLngBoundsExpression, o: L.ImageOverlayOptions) => L.ImageOverlay)("", bounds, opts);
}
