// Entry of vendor.js: three.js, its OrbitControls and urdf-loader as one classic script
// (an IIFE that sets window.MS3), so the viewer runs from file:// with no module loading.
// Rebuild: see worker/viewer_assets/README.md.
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import URDFLoader from 'urdf-loader';

window.MS3 = { THREE, OrbitControls, URDFLoader };
