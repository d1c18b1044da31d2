<!--
  sibenik: the paper's Sibenik scene (Yoshida et al., Fig. 4; Table 1: 75,284 triangles,
  7,785 VPLs, 2,950 cache points, 1024 x 768).

  What it is for: a cathedral interior lit by daylight through its windows.  The camera
  stands near the west entrance, 4.3 units above the floor, and looks down the nave to
  the altar: pillars and arcades in the foreground, the glowing apse and dome windows far
  away.  The light enters high up (clerestory, dome drum, apse), so most surfaces are lit
  by bounced light and the pillars and arches make the visibility change sharply.

  Data: the geometry is the 75,284-triangle version of "Sibenik by Marko Dabrovic, with
  holes corrected by Kenzie Lamar at Vicarious Visions and high-resolution texture and
  bump maps painted by Morgan McGuire" (originally from hdri.cgtechniques.com/~sibenik2;
  see copyright.txt; no licence terms came with it), from
  github.com/taqu/BoundingVolumeHierarchy @ 62fa08675d851949e653e102995ec8cd8e2b5384
  (sibenik.zip, sibenik.bin).  Its materials were transferred from the OBJ of
  github.com/nolmoonen/cuda-lbvh @ 605802671beb6473b74a43552168f61e63af46db (73,381
  triangles by an exactly matching centroid, 1,903 by the nearest one); the Kd values are
  those of sibenik.mtl as in github.com/HugoPeters1024/cuda_pathtracer @
  0dec852375737116d32b63550b80d3604be6b838 (McGuire's export of 25.07.2011).

  Changed: meshes/<material>.obj.gz is that mesh split by material (14 used), vertices
  copied as they are (scenes/tools/make_paper_scenes.py rebuilds them).  No textures
  (none came with the data): every material is a two-sided diffuse with the .mtl's Kd
  (two-sided because the source's winding is not consistent).  Glass: staklo_crveno
  keeps its Kd (0.441, 0.104, 0.049); staklo_plavo, staklo_zeleno and staklo_zuto have
  Kd 0 (they are transmissive in the source; transmission is not simulated), so they are
  a dim diffuse 0.25 x their transmission colour Tf.  The glass stays in the geometry
  (its 1,471 triangles are part of the paper's 75,284): it fills only the west facade's
  rose window, which has no light behind it, so it blocks no light.
  Lights (the source has none): daylight through the windows.  meshes/window_panes.obj.gz
  holds 35 emissive panes (70 triangles), one per window opening, found from the window
  lattices: 12 clerestory windows of the nave, 16 in the dome's drum, 5 in the apse, 2 in
  the west facade's aisles; each sits in its window's reveal just inside the lattice and
  emits into the church, radiance $window_radiance (a slightly warm white).
  Camera (the source has none): eye (-17, -11, 0), target (10, -8, 0), horizontal fov 70.

  Triangles: 75,284 (the paper's) + 70 (window panes) = 75,354.  Nine zero-area
  triangles of the source are kept (the loader reports them as its only warning).

  Parameters: resx, resy (film); max_depth (Mitsuba's meaning: 2 = direct light only,
  -1 = unbounded; -1 here because the paper distributes VPLs as Dachsbacher et al. 2014
  do, by light paths that Russian roulette ends, and this interior is lit mostly by
  bounced light);
  vpls, cache_points (the paper's counts); window_radiance (20, 19, 17).
-->
<scene version="3.0.0">
    <default name="resx" value="1024"/>
    <default name="resy" value="768"/>
    <default name="max_depth" value="-1"/>
    <default name="vpls" value="7785"/>
    <default name="cache_points" value="2950"/>
    <default name="window_radiance" value="20, 19, 17"/>
    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="70"/>
        <float name="near_clip" value="0.01"/>
        <float name="far_clip" value="1000"/>
        <transform name="to_world">
            <lookat origin="-17, -11, 0" target="10, -8, 0" up="0, 1, 0"/>
        </transform>
        <film type="hdrfilm">
            <integer name="width" value="$resx"/>
            <integer name="height" value="$resy"/>
        </film>
    </sensor>
    <bsdf type="diffuse" id="pane">
        <rgb name="reflectance" value="0"/>
    </bsdf>
    <bsdf type="twosided" id="kamen_zid">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.734118, 0.730588, 0.674118"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="kamen_zid_parapet">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.734118, 0.730588, 0.674118"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="kamen_zid_prozor">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.734118, 0.730588, 0.674118"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="pod">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.734118, 0.709412, 0.674118"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="pod_rub">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.734118, 0.730588, 0.674118"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="pod_tepih">
        <bsdf type="diffuse"><rgb name="reflectance" value="1, 0.12, 0.1"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="rozeta">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.734118, 0.730588, 0.674118"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="sprljci">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.784314, 0.784314, 0.784314"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="staklo_crveno"> <!-- glass with a non-zero Kd: that Kd -->
        <bsdf type="diffuse"><rgb name="reflectance" value="0.441176, 0.103922, 0.04902"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="staklo_plavo"> <!-- Kd 0 in the .mtl: 0.25 x its Tf 0.082353, 0.145098, 0.784314 -->
        <bsdf type="diffuse"><rgb name="reflectance" value="0.0205882, 0.0362745, 0.196078"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="staklo_zeleno"> <!-- Kd 0 in the .mtl: 0.25 x its Tf 0.066667, 0.631373, 0.07451 -->
        <bsdf type="diffuse"><rgb name="reflectance" value="0.0166668, 0.157843, 0.0186275"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="staklo_zuto"> <!-- Kd 0 in the .mtl: 0.25 x its Tf 1, 0.890196, 0.007843 -->
        <bsdf type="diffuse"><rgb name="reflectance" value="0.25, 0.222549, 0.00196075"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="stupovi">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.734118, 0.730588, 0.674118"/></bsdf>
    </bsdf>
    <bsdf type="twosided" id="zid_vani">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.734118, 0.730588, 0.674118"/></bsdf>
    </bsdf>
    <shape type="obj" id="kamen_zid_mesh">
        <string name="filename" value="meshes/kamen_zid.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="kamen_zid"/>
    </shape>
    <shape type="obj" id="kamen_zid_parapet_mesh">
        <string name="filename" value="meshes/kamen_zid_parapet.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="kamen_zid_parapet"/>
    </shape>
    <shape type="obj" id="kamen_zid_prozor_mesh">
        <string name="filename" value="meshes/kamen_zid_prozor.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="kamen_zid_prozor"/>
    </shape>
    <shape type="obj" id="pod_mesh">
        <string name="filename" value="meshes/pod.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="pod"/>
    </shape>
    <shape type="obj" id="pod_rub_mesh">
        <string name="filename" value="meshes/pod_rub.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="pod_rub"/>
    </shape>
    <shape type="obj" id="pod_tepih_mesh">
        <string name="filename" value="meshes/pod_tepih.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="pod_tepih"/>
    </shape>
    <shape type="obj" id="rozeta_mesh">
        <string name="filename" value="meshes/rozeta.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="rozeta"/>
    </shape>
    <shape type="obj" id="sprljci_mesh">
        <string name="filename" value="meshes/sprljci.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="sprljci"/>
    </shape>
    <shape type="obj" id="staklo_crveno_mesh">
        <string name="filename" value="meshes/staklo_crveno.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="staklo_crveno"/>
    </shape>
    <shape type="obj" id="staklo_plavo_mesh">
        <string name="filename" value="meshes/staklo_plavo.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="staklo_plavo"/>
    </shape>
    <shape type="obj" id="staklo_zeleno_mesh">
        <string name="filename" value="meshes/staklo_zeleno.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="staklo_zeleno"/>
    </shape>
    <shape type="obj" id="staklo_zuto_mesh">
        <string name="filename" value="meshes/staklo_zuto.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="staklo_zuto"/>
    </shape>
    <shape type="obj" id="stupovi_mesh">
        <string name="filename" value="meshes/stupovi.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="stupovi"/>
    </shape>
    <shape type="obj" id="zid_vani_mesh">
        <string name="filename" value="meshes/zid_vani.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="zid_vani"/>
    </shape>
    <shape type="obj" id="window_panes">
        <string name="filename" value="meshes/window_panes.obj.gz"/>
        <boolean name="face_normals" value="true"/>
        <ref id="pane"/>
        <emitter type="area"><rgb name="radiance" value="$window_radiance"/></emitter>
    </shape>
</scene>
