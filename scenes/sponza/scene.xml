<!--
  sponza: the paper's Sponza scene (Yoshida et al., Fig. 5; Table 1: 66,450 triangles,
  6,479 VPLs, 1,728 cache points, 1024 x 768).

  What it is for: an atrium whose two storeys of arcades see the light only partly.  A
  "sun" above the open roof lights one side of the upper gallery and the atrium's floor
  directly, through the roof opening at a slant; the arches and pillars cast shadows
  across the galleries, and the rest of the building is lit by bounced light, so the
  visibility between VPLs and shading points changes sharply around arches and pillars.

  Data: the Dabrovic Sponza atrium (the original ~66k-triangle model, not Crytek's 2010
  remake): "Sponza modeled by Marko Dabrovic, with UVs and crack errors fixed by Kenzie
  Lamar at Vicarious Visions. Bump maps painted by Morgan McGuire" (original from
  hdri.cgtechniques.com/~sponza; no licence terms came with it).  copyright.txt, which
  says so, is the one of McGuire's archive copy (github.com/kevinriehm/dabrovic-sponza @
  2bdd82d98d4d6ce7c15be63f6b30e39953575faa); the Mitsuba copy came without one.
  sponza.serialized and textures/*.JPG are unmodified copies of Mitsuba's 0.4 example
  scene (github.com/seerier/mitsuba @ efe477f637cbe37236575e42e97ee2d79275eab5,
  scenes/sponza/, "Automatically converted from COLLADA"); only the 10 textures the
  materials use are copied.

  Changed from that scene (sponza.xml): written with Mitsuba 3 names; the integrator
  (irrcache + photonmapper) is a path integrator with $max_depth; the phong material
  sp_00_svod is diffuse with its diffuse colour (0.941, 0.867, 0.737) (specular 0.034
  dropped); object4's maxSmoothAngle dropped; the light, a sphere of radius 0.1 at
  (0, 17, 0) with radiance 5000, is replaced by a 4 x 4 rectangle 30 units up at
  (4, 30, 9) facing down (radiance $sun_radiance), so that the sunlight falls through the
  roof opening at a slant and leaves part of the arcades in shadow; the film is
  $resx x $resy (was 768 x 575; the horizontal field of view, 90.47 degrees, is kept).
  Shapes, transforms, texture assignments and the camera are as in the source.

  Triangles: 66,445 (the 37 mesh shapes; the paper states 66,450, the original OBJ has
  66,454) + 2 (the light) = 66,447.  Textured (bitmap reflectances), no warnings.

  Parameters: resx, resy (film); max_depth (Mitsuba's meaning: 2 = direct light only,
  -1 = unbounded; -1 here because the paper distributes VPLs as Dachsbacher et al. 2014
  do, by light paths that Russian roulette ends, and most of this scene is lit by
  several bounces);
  vpls, cache_points (the paper's counts); sun_radiance (1500).
-->
<scene version="3.0.0">
    <default name="resx" value="1024"/>
    <default name="resy" value="768"/>
    <default name="max_depth" value="-1"/>
    <default name="vpls" value="6479"/>
    <default name="cache_points" value="1728"/>
    <default name="sun_radiance" value="1500"/>
    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="90.4701"/>
        <string name="fov_axis" value="x"/>
        <float name="near_clip" value="1"/>
        <float name="far_clip" value="1000"/>
        <transform name="to_world">
            <lookat origin="14.4499, 6.89415, -1.18547" target="13.4563, 6.78438, -1.15861" up="-0.109708, 0.993957, 0.00374357"/>
        </transform>
        <film type="hdrfilm">
            <integer name="width" value="$resx"/>
            <integer name="height" value="$resy"/>
        </film>
    </sensor>
    <bsdf type="diffuse" id="sp_00_luk_mali">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/sp_luk.JPG"/>
        </texture>
    </bsdf>
    <bsdf type="diffuse" id="sp_svod_kapitel">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/00_skap.JPG"/>
        </texture>
    </bsdf>
    <bsdf type="diffuse" id="sp_01_stub_baza_">
        <rgb name="reflectance" value="0.784314 0.784314 0.784314"/>
    </bsdf>
    <bsdf type="diffuse" id="sp_01_stub_kut">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/01_STUB.JPG"/>
        </texture>
    </bsdf>
    <bsdf type="diffuse" id="sp_00_stup">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/01_STUB.JPG"/>
        </texture>
    </bsdf>
    <bsdf type="diffuse" id="sp_01_stub_baza">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/01_S_ba.JPG"/>
        </texture>
    </bsdf>
    <bsdf type="diffuse" id="sp_01_stub">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/01_STUB.JPG"/>
        </texture>
    </bsdf>
    <bsdf type="diffuse" id="sp_01_stup">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/x01_st.JPG"/>
        </texture>
    </bsdf>
    <bsdf type="diffuse" id="sp_vijenac">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/00_skap.JPG"/>
        </texture>
    </bsdf>
    <bsdf type="diffuse" id="sp_00_pod">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/KAMEN.JPG"/>
        </texture>
    </bsdf>
    <!-- sp_00_svod: phong in the source (specular 0.034, exponent 1.07): its diffuse colour only -->
    <bsdf type="diffuse" id="sp_00_svod">
        <rgb name="reflectance" value="0.941177 0.866667 0.737255"/>
    </bsdf>
    <bsdf type="diffuse" id="sp_02_reljef">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/reljef.JPG"/>
        </texture>
    </bsdf>
    <bsdf type="diffuse" id="sp_01_luk_a">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/sp_luk.JPG"/>
        </texture>
    </bsdf>
    <bsdf type="diffuse" id="sp_zid_vani">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/KAMEN.JPG"/>
        </texture>
    </bsdf>
    <bsdf type="diffuse" id="sp_01_stup_baza">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/01_S_ba.JPG"/>
        </texture>
    </bsdf>
    <bsdf type="diffuse" id="sp_00_zid">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/KAMEN.JPG"/>
        </texture>
    </bsdf>
    <bsdf type="diffuse" id="sp_00_prozor">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/prozor1.JPG"/>
        </texture>
    </bsdf>
    <bsdf type="diffuse" id="sp_00_vrata_krug">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/vrata_kr.JPG"/>
        </texture>
    </bsdf>
    <bsdf type="diffuse" id="sp_00_vrata_kock">
        <texture type="bitmap" name="reflectance">
            <string name="filename" value="textures/vrata_ko.JPG"/>
        </texture>
    </bsdf>
    <!-- the sun: 4 x 4, 30 units up, facing down (the atrium's floor is at y = 0, the roof at y = 15.7) -->
    <bsdf type="diffuse" id="sun_black">
        <rgb name="reflectance" value="0"/>
    </bsdf>
    <shape type="rectangle" id="sun">
        <transform name="to_world">
            <scale value="2"/>
            <rotate x="1" angle="90"/>
            <translate x="4" y="30" z="9"/>
        </transform>
        <ref id="sun_black"/>
        <emitter type="area">
            <rgb name="radiance" value="$sun_radiance"/>
        </emitter>
    </shape>
    <shape type="serialized" id="arcs_floor_small-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="0"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_luk_mali"/>
    </shape>
    <shape type="serialized" id="arcs_03-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="1"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_luk_mali"/>
    </shape>
    <shape type="serialized" id="object32-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="2"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_svod_kapitel"/>
    </shape>
    <shape type="serialized" id="object31-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="3"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_01_stub_baza_"/>
    </shape>
    <shape type="serialized" id="pillar_corners-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="4"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_01_stub_kut"/>
    </shape>
    <shape type="serialized" id="pillar_floor-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="5"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_stup"/>
    </shape>
    <shape type="serialized" id="object28-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="6"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_01_stub_baza"/>
    </shape>
    <shape type="serialized" id="object27-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="7"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_luk_mali"/>
    </shape>
    <shape type="serialized" id="pillar_quader-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="8"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_01_stub"/>
    </shape>
    <shape type="serialized" id="pillar_round-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="9"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_01_stup"/>
    </shape>
    <shape type="serialized" id="arcs_floor_long-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="10"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_luk_mali"/>
    </shape>
    <shape type="serialized" id="object23-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="11"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_vijenac"/>
    </shape>
    <shape type="serialized" id="floors-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="12"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_pod"/>
    </shape>
    <shape type="serialized" id="object21-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="13"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_svod"/>
    </shape>
    <shape type="serialized" id="puillar_floor_corner-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="14"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_stup"/>
    </shape>
    <shape type="serialized" id="object19-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="15"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_luk_mali"/>
    </shape>
    <shape type="serialized" id="relief-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="16"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_02_reljef"/>
    </shape>
    <shape type="serialized" id="arcs_small-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="17"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_01_luk_a"/>
    </shape>
    <shape type="serialized" id="holes-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="18"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_01_stup"/>
    </shape>
    <shape type="serialized" id="outside01-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="19"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_zid_vani"/>
    </shape>
    <shape type="serialized" id="arcs_long-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="20"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_01_luk_a"/>
    </shape>
    <shape type="serialized" id="parapet-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="21"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_01_luk_a"/>
    </shape>
    <shape type="serialized" id="round_holes-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="22"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_01_luk_a"/>
    </shape>
    <shape type="serialized" id="ceiling-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="23"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_svod"/>
    </shape>
    <shape type="serialized" id="arcs_01-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="24"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_01_luk_a"/>
    </shape>
    <shape type="serialized" id="object6-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="25"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_svod_kapitel"/>
    </shape>
    <shape type="serialized" id="object5-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="26"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_svod_kapitel"/>
    </shape>
    <shape type="serialized" id="object4-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="27"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_luk_mali"/>
    </shape>
    <shape type="serialized" id="object3-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="28"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_01_stup_baza"/>
    </shape>
    <shape type="serialized" id="arcs_02-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="29"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_01_luk_a"/>
    </shape>
    <shape type="serialized" id="arcs_04-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="30"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_luk_mali"/>
    </shape>
    <shape type="serialized" id="walls-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="31"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_zid"/>
    </shape>
    <shape type="serialized" id="walls-lib_1">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="32"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_prozor"/>
    </shape>
    <shape type="serialized" id="walls-lib_2">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="33"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_vrata_krug"/>
    </shape>
    <shape type="serialized" id="windows-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="34"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_prozor"/>
    </shape>
    <shape type="serialized" id="doors-lib_0">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="35"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_vrata_kock"/>
    </shape>
    <shape type="serialized" id="doors-lib_1">
        <string name="filename" value="sponza.serialized"/>
        <integer name="shape_index" value="36"/>
        <transform name="to_world"><matrix value="1 0 0 0.00724 0 1 1.39626e-07 0.093312 0 -1.39626e-07 1 0.00149 0 0 0 1"/></transform>
        <ref id="sp_00_vrata_krug"/>
    </shape>
</scene>
