"""Files other tools read and write: airspace, tracks and missions in and out (QGC .plan,
GeoJSON, KML, WPL, CSV), and loading a scenario from any path."""
