<?xml version="1.0" encoding="utf-8"?>
<!-- Test fixture (Mitsuba 3 snake_case): every supported element once. box_camel.xml is the same scene in 0.5 camelCase. -->
<scene version="3.0.0">
    <default name="spp" value="16"/>
    <default name="resx" value="64"/>
    <default name="resy" value="48"/>
    <default name="max_depth" value="5"/>
    <default name="vpls" value="100"/>
    <default name="light_r" value="10"/>
    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <string name="fov_axis" value="y"/>
        <float name="near_clip" value="0.1"/>
        <float name="far_clip" value="100"/>
        <transform name="to_world">
            <lookat origin="0, 1, 5" target="0, 1, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$resx"/>
            <integer name="height" value="$resy"/>
        </film>
    </sensor>
    <bsdf type="twosided" id="grey">
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.5, 0.4, 0.3"/>
        </bsdf>
    </bsdf>
    <bsdf type="roughplastic" id="plastic">
        <rgb name="diffuse_reflectance" value="0.2 0.3 0.4"/>
        <float name="alpha" value="0.1"/>
    </bsdf>
    <shape type="rectangle" id="Floor">
        <transform name="to_world">
            <rotate x="1" angle="-90"/>
            <scale value="2"/>
        </transform>
        <ref id="grey"/>
    </shape>
    <shape type="cube" id="Box">
        <transform name="to_world">
            <scale x="0.25" y="0.5" z="0.25"/>
            <translate x="0.5" y="0.5" z="0"/>
        </transform>
        <ref id="plastic"/>
    </shape>
    <shape type="obj" id="Quad">
        <string name="filename" value="meshes/quad.obj"/>
        <boolean name="face_normals" value="true"/>
        <boolean name="flip_normals" value="false"/>
        <transform name="to_world">
            <translate value="0 0 -1"/>
        </transform>
        <bsdf type="diffuse">
            <spectrum name="reflectance" value="0.5"/>
        </bsdf>
    </shape>
    <shape type="sphere" id="Lamp">
        <point name="center" x="0" y="1.8" z="0"/>
        <float name="radius" value="0.1"/>
        <emitter type="area">
            <rgb name="radiance" value="$light_r, 8, 6"/>
        </emitter>
    </shape>
    <shape type="disk" id="Spot">
        <transform name="to_world">
            <scale value="0.2"/>
            <rotate x="1" angle="90"/>
            <translate x="-0.5" y="1.9" z="0"/>
        </transform>
        <emitter type="area">
            <spectrum name="radiance" value="400:1, 700:1"/>
        </emitter>
    </shape>
    <emitter type="point">
        <point name="position" x="0" y="1.5" z="1"/>
        <spectrum name="intensity" value="5"/>
    </emitter>
</scene>
