"""Task importers: CoBRA task files and mesh obstacle files (STL, OBJ, PLY) to task specs."""
