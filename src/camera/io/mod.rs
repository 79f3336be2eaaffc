//! Camera files: OpenCV FileStorage YAML/XML, mrcal `.cameramodel`, Metashape XML, COLMAP
//! `cameras.txt`.
