<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
	<ControlSet name="broken">
		<objects>
			<ControlLinear name="TRIlong.excitation">
				<use_steps>true</use_steps><x_nodes><