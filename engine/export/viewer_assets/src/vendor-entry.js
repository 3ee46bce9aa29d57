// Entry of vendor.js: the parts of three.js the viewer uses (window.MS3.THREE), its
// OrbitControls and urdf-loader, as one classic script (an IIFE that sets window.MS3),
// so the viewer runs from file:// with no module loading.  Named imports let esbuild
// drop the rest of three (840 KB -> 667 KB); tests/test_viewer.py checks that every
// THREE.X in viewer.js is listed here.  Rebuild: see engine/export/viewer_assets/README.md.
import {
  AxesHelper, Box3, BoxGeometry, BufferGeometry, Color, CylinderGeometry, DirectionalLight, DoubleSide,
  EdgesGeometry, Float32BufferAttribute, GridHelper, Group, HemisphereLight, Line, LineBasicMaterial,
  LineSegments, MathUtils, Matrix4, Mesh, MeshBasicMaterial, MeshLambertMaterial, PerspectiveCamera, Scene,
  SphereGeometry, Vector2, Vector3, WebGLRenderTarget, WebGLRenderer,
} from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import URDFLoader from 'urdf-loader';

const THREE = {
  AxesHelper, Box3, BoxGeometry, BufferGeometry, Color, CylinderGeometry, DirectionalLight, DoubleSide,
  EdgesGeometry, Float32BufferAttribute, GridHelper, Group, HemisphereLight, Line, LineBasicMaterial,
  LineSegments, MathUtils, Matrix4, Mesh, MeshBasicMaterial, MeshLambertMaterial, PerspectiveCamera, Scene,
  SphereGeometry, Vector2, Vector3, WebGLRenderTarget, WebGLRenderer,
};
window.MS3 = { THREE, OrbitControls, URDFLoader };
