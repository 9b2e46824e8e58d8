// The robots: a marker with its heading and its path on the map, and the
// list with each one's session and pose; an ended session's robot is grey.
import * as L from "leaflet";
import { $ } from "./dom.js";
import { formatAngle } from "./format.js";
import { robotLayer } from "./mapView.js";
import type { RobotPose } from "./gen/sonomap/v1/viewer_pb.js";

const robots = new Map<string, { marker: L.Marker; path: L.Polyline; pose: RobotPose }>();

function robotIcon(theta: number, live: boolean): L.DivIcon {
  const rot = (-theta * 180) / Math.PI; // world counterclockwise, screen clockwise
  const fill = live ? "#1565c0" : "#90a4ae";
  const html = `<svg xmlns="http://www.w3.org/2000/svg" width="22" height="22" viewBox="-11 -11 22 22"><g transform="rotate(${rot.toFixed(1)})"><path d="M10,0 L-7,-7 L-3,0 L-7,7 Z" fill="${fill}" stroke="#fff" stroke-width="1.2"/></g></svg>`;
  return L.divIcon({ html, className: "robot-icon", iconSize: [22, 22], iconAnchor: [11, 11] });
}

// A snapshot's robots replace every one drawn.
export function clearRobots(): void {
  for (const r of robots.values()) {
    r.marker.remove();
    r.path.remove();
  }
  robots.clear();
}

// Poses (a snapshot's carry each robot's trajectory so far).
export function drawRobots(poses: RobotPose[], withTrajectories: boolean): void {
  for (const p of poses) {
    const pose = p.pose;
    if (!pose) continue;
    let r = robots.get(p.robot);
    if (!r || r.pose.sessionId !== p.sessionId) {
      r?.marker.remove();
      r?.path.remove();
      const path = L.polyline(withTrajectories ? p.trajectory.map((q) => [q.y, q.x] as L.LatLngTuple) : [], { color: "#1565c0", weight: 2, opacity: 0.7 }).addTo(robotLayer);
      const marker = L.marker([pose.y, pose.x], { icon: robotIcon(pose.theta, p.live), title: p.robot, zIndexOffset: 1000 }).addTo(robotLayer);
      r = { marker, path, pose: p };
      robots.set(p.robot, r);
    }
    const last = r.path.getLatLngs() as L.LatLng[];
    const tail = last[last.length - 1];
    if (!tail || Math.hypot(tail.lng - pose.x, tail.lat - pose.y) >= 0.05) r.path.addLatLng([pose.y, pose.x]);
    r.marker.setLatLng([pose.y, pose.x]);
    r.marker.setIcon(robotIcon(pose.theta, p.live));
    r.pose = p;
  }
  $("robots").replaceChildren(
    ...[...robots.values()].map(({ pose: p }) => {
      const li = document.createElement("li");
      const q = p.pose!;
      li.textContent = `${p.robot} (session ${p.sessionId}${p.live ? ", live" : ", ended"}): x ${q.x.toFixed(2)}, y ${q.y.toFixed(2)}, heading ${formatAngle(q.theta)}`;
      return li;
    }),
  );
}
