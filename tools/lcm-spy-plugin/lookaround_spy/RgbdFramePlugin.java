// An lcm-spy plugin (LCM's SpyPlugin interface) for lookaround.rgbd_frame_t: right-click an RGB-D channel,
// "RGB-D images", and a window shows the latest frame's colour and depth side by side, refreshed 10 times a
// second. lcm-spy finds it on the classpath (tools/lcm-spy puts it there) as it finds our types.
//
// Depth is drawn grey from near (white) to far (black) over 0.3..8 m; DEPTH_INVALID pixels are red.

package lookaround_spy;

import java.awt.Color;
import java.awt.Graphics;
import java.awt.event.ActionEvent;
import java.awt.image.BufferedImage;

import javax.swing.AbstractAction;
import javax.swing.Action;
import javax.swing.JDesktopPane;
import javax.swing.JInternalFrame;
import javax.swing.JPanel;
import javax.swing.Timer;

import lcm.spy.ChannelData;
import lcm.spy.SpyPlugin;

public class RgbdFramePlugin implements SpyPlugin {
    public boolean canHandle(long fingerprint) {
        return fingerprint == lookaround.rgbd_frame_t.LCM_FINGERPRINT;
    }

    public Action getAction(JDesktopPane desktop, ChannelData cd) {
        return new AbstractAction("RGB-D images") {
            public void actionPerformed(ActionEvent e) {
                JInternalFrame frame = new JInternalFrame("RGB-D: " + cd.name, true, true, true, true);
                View view = new View(cd);
                frame.setContentPane(view);
                frame.setSize(660, 280);
                frame.setVisible(true);
                desktop.add(frame);
                new Timer(100, t -> view.repaint()).start();
            }
        };
    }

    /** The colour and the depth of a frame as images (null where the frame does not hold them). */
    public static BufferedImage[] images(lookaround.rgbd_frame_t f) {
        int w = f.width, h = f.height, n = w * h;
        BufferedImage colour = null, depth = null;
        if (w > 0 && h > 0 && f.color_rgb8 != null && f.color_rgb8.length >= 3 * n) {
            colour = new BufferedImage(w, h, BufferedImage.TYPE_INT_RGB);
            for (int i = 0; i < n; i++) {
                int r = f.color_rgb8[3 * i] & 0xff, g = f.color_rgb8[3 * i + 1] & 0xff, b = f.color_rgb8[3 * i + 2] & 0xff;
                colour.setRGB(i % w, i / w, (r << 16) | (g << 8) | b);
            }
        }
        if (w > 0 && h > 0 && f.depth_z16 != null && f.depth_z16.length >= 2 * n) {
            depth = new BufferedImage(w, h, BufferedImage.TYPE_INT_RGB);
            for (int i = 0; i < n; i++) {
                int raw = (f.depth_z16[2 * i] & 0xff) | ((f.depth_z16[2 * i + 1] & 0xff) << 8);
                int rgb;
                if (raw == lookaround.rgbd_frame_t.DEPTH_INVALID) {
                    rgb = 0xff0000;
                } else {
                    double m = raw * f.depth_scale_m;
                    int grey = (int) Math.round(255 * (1 - Math.min(1, Math.max(0, (m - 0.3) / 7.7))));
                    rgb = (grey << 16) | (grey << 8) | grey;
                }
                depth.setRGB(i % w, i / w, rgb);
            }
        }
        return new BufferedImage[] {colour, depth};
    }

    static class View extends JPanel {
        private final ChannelData cd;

        View(ChannelData cd) {
            this.cd = cd;
        }

        protected void paintComponent(Graphics g) {
            super.paintComponent(g);
            Object last = cd.last;
            if (!(last instanceof lookaround.rgbd_frame_t)) {
                g.drawString("waiting for a frame on " + cd.name, 10, 20);
                return;
            }
            lookaround.rgbd_frame_t f = (lookaround.rgbd_frame_t) last;
            BufferedImage[] im = images(f);
            int half = Math.max(1, (getWidth() - 10) / 2);
            int h = f.width > 0 ? half * f.height / f.width : 0;
            for (int k = 0; k < 2; k++) {
                if (im[k] != null) {
                    g.drawImage(im[k], k * (half + 10), 0, half, h, null);
                }
            }
            g.setColor(Color.DARK_GRAY);
            g.drawString("sequence " + f.sequence + ", " + f.width + "x" + f.height, 10, h + 15);
        }
    }
}
